"""Monte Carlo sweeps of the landing envelope (``sitl-vehicle sweep``).

* ``plan``: the sweep file as axes, values, seeded samples and run ids (pure);
* ``worker``: one run, the lockstep flight core, in a pool or a Dask worker;
* ``runner``: checks every point, runs on a local process pool or a Dask cluster,
  appends each result (``results``: DIR/results.csv, resumable), shows ``progress``;
* ``aggregate`` (pure) and ``plots``: heat maps, the CDF and DIR/summary.md.
"""
