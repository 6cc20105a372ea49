"""The names a command line offers (argparse choices), from light modules only: the
parser is built before any command runs, and a short command loads no more than it
needs (gcs/cli.py)."""
from __future__ import annotations

from pymavlink.dialects.v20 import common as M

from sitl_vehicle.core.modes import ROVER_MODES  # noqa: F401 (a choice of gcs up, gcs mode)
from sitl_vehicle.world.path_codes import CODES, EXTERNAL

FAILURE_UNITS = {"mocap": M.FAILURE_UNIT_SENSOR_VIO, "vio": M.FAILURE_UNIT_SENSOR_VIO,
                 "motor": M.FAILURE_UNIT_SYSTEM_MOTOR}
FAILURE_TYPES = {"ok": M.FAILURE_TYPE_OK, "off": M.FAILURE_TYPE_OFF,
                 "stuck": M.FAILURE_TYPE_STUCK, "garbage": M.FAILURE_TYPE_GARBAGE,
                 "wrong": M.FAILURE_TYPE_WRONG, "slow": M.FAILURE_TYPE_SLOW,
                 "delayed": M.FAILURE_TYPE_DELAYED, "intermittent": M.FAILURE_TYPE_INTERMITTENT}
# the scripted paths by name; EXTERNAL (a rover known from outside) is no path to set
PATHS = {name: code for name, code in CODES.items() if code != EXTERNAL}
