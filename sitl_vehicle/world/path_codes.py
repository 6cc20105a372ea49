"""The rover's path codes by name (``gcs rover path NAME``, the rover's CMD_SET_PATH,
configs' ``rover.path``), apart from the compiled paths of sitl_vehicle/world/rover.py so
that a ground-station command reads them without loading the compiler."""

CODES = {"paper": 0, "static": 1, "line": 2, "circle": 3, "figure8": 4, "random": 5,
         "external": 6}
EXTERNAL = 6  # a rover known from outside (its truth over zenoh): x, y, vx, vy, t_ref
CMD_SET_PATH = 31010      # ours (MAV_CMD_USER_1 range): param1 path, param2 speed, param3 size
