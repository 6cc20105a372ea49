"""The names the flight core and its MAVLink face share: PX4 flight modes and their
custom_mode encoding (``main << 16 | sub << 24``), MAV_LANDED_STATE, MAV_RESULT, and
the commander's reference source and motor state. One definition each."""
from __future__ import annotations

from enum import Enum, IntEnum


class FlightMode(Enum):
    """PX4 flight modes as (main mode, sub mode)."""
    MANUAL = (1, 0)
    ALTCTL = (2, 0)
    POSCTL = (3, 0)
    AUTO_READY = (4, 1)
    AUTO_TAKEOFF = (4, 2)
    AUTO_LOITER = (4, 3)
    AUTO_MISSION = (4, 4)
    AUTO_RTL = (4, 5)
    AUTO_LAND = (4, 6)
    AUTO_FOLLOW_TARGET = (4, 8)
    AUTO_PRECLAND = (4, 9)
    OFFBOARD = (6, 0)

    @property
    def custom_mode(self) -> int:
        main, sub = self.value
        return main << 16 | sub << 24

    @property
    def px4_name(self) -> str:
        return self.name.replace("AUTO_", "AUTO.")

    @classmethod
    def from_custom_mode(cls, custom_mode: int) -> "FlightMode":
        main, sub = (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF
        return cls.from_main_sub(main, sub)

    @classmethod
    def from_main_sub(cls, main: int, sub: int) -> "FlightMode":
        for m in cls:
            if m.value == (main, sub):
                return m
        if main == 4 and sub == 0:
            return cls.AUTO_LOITER
        raise ValueError(f"unknown PX4 mode main={main} sub={sub}")

    @classmethod
    def from_name(cls, name: str) -> "FlightMode":
        key = name.strip().upper().replace(".", "_")
        aliases = {"HOLD": "AUTO_LOITER", "LOITER": "AUTO_LOITER", "TAKEOFF": "AUTO_TAKEOFF",
                   "LAND": "AUTO_LAND", "RTL": "AUTO_RTL", "MISSION": "AUTO_MISSION",
                   "FOLLOW": "AUTO_FOLLOW_TARGET", "FOLLOW_TARGET": "AUTO_FOLLOW_TARGET",
                   "PRECLAND": "AUTO_PRECLAND", "POSITION": "POSCTL"}
        key = aliases.get(key, key)
        try:
            return cls[key]
        except KeyError:
            raise ValueError(f"unknown mode {name!r}") from None


class LandedState(IntEnum):
    """MAV_LANDED_STATE."""
    UNDEFINED = 0
    ON_GROUND = 1
    IN_AIR = 2
    TAKEOFF = 3
    LANDING = 4


class MavResult(IntEnum):
    ACCEPTED = 0
    TEMPORARILY_REJECTED = 1
    DENIED = 2
    UNSUPPORTED = 3
    FAILED = 4
    IN_PROGRESS = 5


class RefSource(Enum):
    ANCHOR = "anchor"
    ROVER = "rover"


class Motors(Enum):
    OFF = "off"
    IDLE = "idle"
    FLY = "fly"


# the rover's modes (PX4 rover custom modes): name: (main mode, sub mode)
ROVER_MODES = {"MANUAL": (1, 0), "AUTO": (4, 4), "HOLD": (4, 3)}
