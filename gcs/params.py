"""``gcs param``: list, get, set, save and load the vehicle's parameters
(PARAM_REQUEST_LIST / PARAM_REQUEST_READ / PARAM_SET); integer parameters travel
bit-cast in the float field, as PX4 sends them."""
from __future__ import annotations

import time
from pathlib import Path

from sitl_vehicle.mavlink.px4 import pack_int_param, unpack_int_param

from .common import EXIT_OK, CliError, say
from .link import AUTOPILOT, M
from .session import with_link

BY_NAME = -1                    # PARAM_REQUEST_READ param_index: look the name up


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
    g.m.mav.param_request_read_send(sysid, AUTOPILOT, name.encode(), BY_NAME)
    m = g.recv(["PARAM_VALUE", "PARAM_ERROR"], 3, sysid, cond=lambda m: m.param_id == name)
    if m is None:
        raise CliError(f"no answer for parameter {name}")
    if m.get_type() == "PARAM_ERROR":
        raise CliError(f"the vehicle has no parameter {name}")
    return m


def set_one(g, sysid, name, text):
    cur = get_one(g, sysid, name)
    try:
        v = float(text)
    except ValueError:
        raise CliError(f"{name}: {text!r} is not a number") from None
    if cur.param_type == M.MAV_PARAM_TYPE_INT32:
        if v != int(v):
            raise CliError(f"{name} is an integer parameter, got {text}")
        wire = pack_int_param(int(v))
    else:
        wire = v
    n = len(g.texts)
    g.m.mav.param_set_send(sysid, AUTOPILOT, name.encode(), wire, cur.param_type)
    m = g.recv(["PARAM_VALUE", "PARAM_ERROR"], 3, sysid, cond=lambda m: m.param_id == name)
    if m is None:
        raise CliError(f"no answer setting {name}")
    if m.get_type() == "PARAM_ERROR":
        g.recv(["STATUSTEXT"], 0.5, sysid)
        raise CliError(f"the vehicle refused {name} = {text}: "
                       f"{'; '.join(g.texts[n:]) or 'out of range'}")
    return m


def _list(g, sysid, args) -> int:
    vals = fetch_all(g, sysid)
    for name in sorted(vals):
        say(f"{name:16s} {value_of(vals[name]):g}")
    return EXIT_OK


def _get(g, sysid, args) -> int:
    say(f"{args.name} = {value_of(get_one(g, sysid, args.name)):g}")
    return EXIT_OK


def _set(g, sysid, args) -> int:
    m = set_one(g, sysid, args.name, args.value)
    say(f"{args.name} = {value_of(m):g}")
    return EXIT_OK


def _save(g, sysid, args) -> int:
    vals = fetch_all(g, sysid)
    Path(args.file).write_text("".join(f"{n}\t{value_of(vals[n])!r}\n" for n in sorted(vals)))
    say(f"saved {len(vals)} parameters to {args.file}")
    return EXIT_OK


def _load(g, sysid, args) -> int:
    lines = [ln.split() for ln in Path(args.file).read_text().splitlines()
             if ln.strip() and not ln.startswith("#")]
    for parts in lines:
        if len(parts) < 2:
            raise CliError(f"{args.file}: bad line {' '.join(parts)!r}")
        set_one(g, sysid, parts[0], parts[1])
    say(f"loaded {len(lines)} parameters from {args.file}")
    return EXIT_OK


ACTIONS = {"list": _list, "get": _get, "set": _set, "save": _save, "load": _load}


def cmd_param(args) -> int:
    def run(session, g, sysid):
        if args.action not in ACTIONS:
            raise CliError(f"unknown param action {args.action}")
        return ACTIONS[args.action](g, sysid, args)
    return with_link(args, run)
