"""``gcs param``: list, get, set, save and load the vehicle's parameters
(PARAM_REQUEST_LIST / PARAM_REQUEST_READ / PARAM_SET); integer parameters travel
bit-cast in the float field, as PX4 sends them. Names are case-insensitive, as in
MAVProxy (``gcs param get mis_takeoff_alt``). Files are QGroundControl's parameter
format (paramfile.py); load also reads gcs's older ``NAME<tab>VALUE`` lines."""
from __future__ import annotations

import math
import struct
import time
from pathlib import Path

from sitl_vehicle.mavlink.px4 import pack_int_param, unpack_int_param

from gcs.common import EXIT_OK, BadInput, CliError, Refused, Timeout, did_you_mean, say
from gcs.protocol.link import AUTOPILOT, M
from gcs.files.paramfile import ParamFileError, format_qgc, parse_param_file
from gcs.stack.session import with_link

BY_NAME = -1                    # PARAM_REQUEST_READ param_index: look the name up


def bad_input(text: str):
    """Input gcs can judge itself: exit 2 with the message, as argparse exits."""
    raise BadInput(text)


def number(name: str, text) -> float:
    """A parameter value as a finite number, or exit 2."""
    try:
        v = float(text)
    except (TypeError, ValueError):
        bad_input(f"{name}: {text!r} is not a number")
    if not math.isfinite(v):
        bad_input(f"{name}: {text!r} is not a finite number")
    return v


def value_of(m):
    return unpack_int_param(m.param_value) if m.param_type == M.MAV_PARAM_TYPE_INT32 \
        else m.param_value


def fetch_all(g, sysid) -> dict:
    g.m.mav.param_request_list_send(sysid, AUTOPILOT)
    vals, count = {}, None
    t0 = time.monotonic()
    while time.monotonic() - t0 < 15 and (count is None or len(vals) < count):
        m = g.recv(["PARAM_VALUE"], 2, sysid)
        if m is None:
            break
        count = m.param_count
        vals[m.param_id] = m
    if count is None or len(vals) < count:
        raise CliError(f"got {len(vals)} of {count} parameters")
    return vals


def get_one(g, sysid, name):
    name = name.upper()
    g.m.mav.param_request_read_send(sysid, AUTOPILOT, name.encode(), BY_NAME)
    m = g.recv(["PARAM_VALUE", "PARAM_ERROR"], 3, sysid, cond=lambda m: m.param_id == name)
    if m is None:
        raise Timeout(f"no answer for parameter {name}")
    if m.get_type() == "PARAM_ERROR":
        raise Refused(f"the vehicle has no parameter {name}{did_you_mean(name, names(g, sysid))}",
                      f"no parameter {name}")
    return m


def names(g, sysid) -> list[str]:
    """The parameter names to suggest from: this vehicle's own table (sitl_vehicle/
    params.py), or what a vehicle of another kind (--connect) lists."""
    if not getattr(g, "foreign", False):
        from sitl_vehicle.params import BY_NAME as OURS
        return list(OURS)
    try:
        return list(fetch_all(g, sysid))
    except CliError:
        return []


def _float32(v: float) -> float:
    return struct.unpack("<f", struct.pack("<f", v))[0]


def set_one(g, sysid, name, text, cur=None):
    """PARAM_SET in the parameter's own type (from its PARAM_VALUE, or ``cur``); the
    echoed value must be the one asked for: PX4 answers a refusal with the current
    value (and this vehicle with PARAM_ERROR too), so anything else is a refusal,
    a CliError with the vehicle's reason."""
    name = name.upper()
    v = number(name, text)
    cur = cur if cur is not None else get_one(g, sysid, name)
    if cur.param_type == M.MAV_PARAM_TYPE_INT32:
        if v != int(v):
            bad_input(f"{name} is an integer parameter, got {text}")
        wire, want = pack_int_param(int(v)), int(v)
    else:
        wire = want = _float32(v)
    n = len(g.texts)
    g.m.mav.param_set_send(sysid, AUTOPILOT, name.encode(), wire, cur.param_type)
    m = g.recv(["PARAM_VALUE", "PARAM_ERROR"], 3, sysid, cond=lambda m: m.param_id == name)
    if m is None:
        raise Timeout(f"no answer setting {name}")
    if m.get_type() == "PARAM_ERROR" or value_of(m) != want:
        # the reason is a STATUSTEXT, often in chunks ("... out of range [0.2, 100]" is
        # longer than one): wait for the whole line, not its first chunk
        g.recv(["STATUSTEXT"], 1.0, sysid, cond=lambda _: len(g.texts) > n)
        why = "; ".join(t.removeprefix("param set refused: ") for t in g.texts[n:]) or ("out of range" if m.get_type() == "PARAM_ERROR"
                                         else f"it stayed {value_of(m):g}")
        raise Refused(f"the vehicle refused {name} = {text}: {why}", why)
    return m


def _list(g, sysid, args) -> int:
    vals = fetch_all(g, sysid)
    for name in sorted(vals):
        say(f"{name:16s} {value_of(vals[name]):g}")
    return EXIT_OK


def _get(g, sysid, args) -> int:
    say(f"{args.name.upper()} = {value_of(get_one(g, sysid, args.name)):g}")
    return EXIT_OK


def _set(g, sysid, args) -> int:
    m = set_one(g, sysid, args.name, args.value)
    say(f"{args.name.upper()} = {value_of(m):g}")
    return EXIT_OK


def _save(g, sysid, args) -> int:
    vals = fetch_all(g, sysid)
    rows = [(n, value_of(vals[n]), vals[n].param_type) for n in sorted(vals)]
    Path(args.file).write_text(format_qgc(rows, sysid, AUTOPILOT))
    say(f"saved {len(vals)} parameters to {args.file} (QGroundControl format)")
    return EXIT_OK


def _load(g, sysid, args) -> int:
    """Set what differs from the vehicle's values (the end is the same as setting
    all, in a fraction of the messages)."""
    vals = fetch_all(g, sysid)
    changed = []
    for name, text, _ in args.rows:
        cur = vals.get(name.upper())
        if cur is None:
            raise CliError(f"{args.file}: the vehicle has no parameter {name}"
                           f"{did_you_mean(name.upper(), vals)}")
        v = float(text)
        same = v == value_of(cur) if cur.param_type == M.MAV_PARAM_TYPE_INT32 else \
            _float32(v) == value_of(cur)
        if not same:
            m = set_one(g, sysid, name, text, cur)
            changed.append(f"{name.upper()} {value_of(cur):g} -> {value_of(m):g}")
    say(f"loaded {len(args.rows)} parameters from {args.file}: {len(changed)} changed"
        + "".join(f"\n  {c}" for c in changed))
    return EXIT_OK


ACTIONS = {"list": _list, "get": _get, "set": _set, "save": _save, "load": _load}


def cmd_param(args) -> int:
    if args.action == "set":
        number(args.name.upper(), args.value)          # bad input before the link: exit 2
    if args.action == "load":
        try:
            args.rows = parse_param_file(Path(args.file).read_text(), args.file)
        except FileNotFoundError:
            bad_input(f"{args.file}: file not found")
        except ParamFileError as e:
            bad_input(str(e))

    def run(session, g, sysid):
        if args.action not in ACTIONS:
            raise CliError(f"unknown param action {args.action}")
        return ACTIONS[args.action](g, sysid, args)
    return with_link(args, run)
