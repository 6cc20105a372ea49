"""The flight log for robotics tools: ``flight.mcap`` (Foxglove, PlotJuggler) and the
live Foxglove WebSocket server, one set of channels (``channels.py``) fed by the
lockstep runner (``lockstep_mcap.py``), by the processes' zenoh and MAVLink
(``live.py``, started by ``gcs up``) and by a run folder's tlogs and truth logs
(``export.py``, ``gcs log export RUN --mcap``)."""
