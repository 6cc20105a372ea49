"""Parameter files: QGroundControl's format, written and read, and gcs's older one,
read. Pure: text in and out.

QGroundControl (what "Save to file" writes and "Load from file" reads)::

    # Onboard parameters for Vehicle 1
    #
    # Vehicle-Id Component-Id Name Value Type
    1	1	LND_DWELL	0.200000002980232239	9
    1	1	LND_RULE	1	6

tab-separated: system id, component id, name, value, MAV_PARAM_TYPE (9 REAL32, 6
INT32; 1-8 the other integer types). The older gcs format is ``NAME<tab>VALUE`` lines.
"""
from __future__ import annotations

import math

REAL32, INT32 = 9, 6
INT_TYPES = (1, 2, 3, 4, 5, 6, 7, 8)     # MAV_PARAM_TYPE_UINT8 .. INT64


class ParamFileError(ValueError):
    """A line that is neither format; the text names the file and line."""


def format_qgc(rows, sysid: int, compid: int) -> str:
    """``rows``: (name, value, MAV_PARAM_TYPE). REAL32 values with 18 significant
    digits, as QGroundControl writes them (the float32 value exactly)."""
    out = [f"# Onboard parameters for Vehicle {sysid}", "#",
           "# Stack: PX4 Pro (sitl_vehicle, EHGO)", "#",
           "# Vehicle-Id Component-Id Name Value Type"]
    for name, value, typ in rows:
        text = str(int(value)) if typ in INT_TYPES else f"{float(value):.18g}"
        out.append(f"{sysid}\t{compid}\t{name}\t{text}\t{typ}")
    return "\n".join(out) + "\n"


def _value(text: str, where: str) -> str:
    try:
        v = float(text)
    except ValueError:
        raise ParamFileError(f"{where}: value {text!r} is not a number") from None
    if not math.isfinite(v):
        raise ParamFileError(f"{where}: value {text!r} is not a finite number")
    return text


def parse_param_file(text: str, path: str = "file") -> list[tuple[str, str, int | None]]:
    """(name, value text, MAV_PARAM_TYPE or None for the old format) of each line."""
    rows, kinds = [], set()
    for i, line in enumerate(text.splitlines(), 1):
        if not line.strip() or line.lstrip().startswith("#"):
            continue
        parts, where = line.split(), f"{path}: line {i}"
        if len(parts) == 5:
            sysid, compid, name, value, typ = parts
            if not (sysid.isdigit() and compid.isdigit() and typ.isdigit()):
                raise ParamFileError(f"{where}: expected 'sysid compid NAME VALUE TYPE' "
                                     "(QGroundControl)")
            if int(typ) not in INT_TYPES + (REAL32,):
                raise ParamFileError(f"{where}: type {typ} is no MAV_PARAM_TYPE we read")
            rows.append((name, _value(value, where), int(typ)))
            kinds.add("qgc")
        elif len(parts) == 2:
            rows.append((parts[0], _value(parts[1], where), None))
            kinds.add("old")
        else:
            raise ParamFileError(f"{where}: expected 'sysid compid NAME VALUE TYPE' "
                                 "(QGroundControl) or 'NAME VALUE' (older gcs)")
    if len(kinds) > 1:
        raise ParamFileError(f"{path}: mixes QGroundControl lines and 'NAME VALUE' lines")
    return rows
