"""``gcs log export RUN --mcap``: RUN/flight.mcap from an earlier run's tlogs and truth
logs (sitl_vehicle/flightlog/export.py), for Foxglove and PlotJuggler."""
from __future__ import annotations

from pathlib import Path

from gcs.common import BadInput, CliError, say


def check_export(args) -> None:
    if not getattr(args, "csv", False) and not getattr(args, "mcap", False):
        raise BadInput("gcs log export: say what to write: --csv and/or --mcap")


def export_mcap(run: Path) -> Path:
    from sitl_vehicle.flightlog.export import export_run
    try:
        out, counts = export_run(run)
    except FileNotFoundError as e:
        raise CliError(str(e)) from None
    say(f"exported {run} -> {out} ({sum(counts.values())} messages on {len(counts)} "
        f"channels: " + ", ".join(f"{t} {n}" for t, n in sorted(counts.items())) + ")")
    return out
