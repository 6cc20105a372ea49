"""How ``gcs status`` and ``gcs watch`` show a snapshot (gcs/commands/status.py): a block of
text (status), a live view redrawn in place with rich (watch on a terminal), one plain
line per update without escape codes (watch into a pipe or a file), or one JSON object
a line (``--json``). A stale field (its message older than status.STALE_S) carries its
age."""
from __future__ import annotations

import json
import sys
import time


def _stale(s: dict, key: str) -> str:
    age = s.get("stale_s", {}).get(key, False)
    if age is False:
        return ""
    return " (stale, never heard)" if age is None else f" (stale {age:.1f} s)"


def _v(s: dict, key: str, unit: str = "") -> str:
    """A field's value with its unit, '?' when it never came, and its staleness."""
    if key not in s:
        return "?"
    return f"{s[key]}{unit}{_stale(s, key)}"


def _mocap(s: dict) -> str:
    return ", ".join(f"{b} {v['rate_hz']} Hz age {1000 * (v['age_s'] or 0):.0f} ms"
                     for b, v in s.get("mocap", {}).items()) + _stale(s, "mocap")


def rows(s: dict) -> list[tuple[str, str]]:
    """(label, text) of every line of the view, in order."""
    if s.get("system") == "gone":
        return [("system", f"GONE: {s['reason']}")]
    out = []
    if s.get("vehicle_time_held"):
        out.append(("clock", f"vehicle time {s['vehicle_time_held']}"))
    out += [("mode", f"{_v(s, 'mode')}  armed {_v(s, 'armed')}  landed "
                     f"{_v(s, 'landed_state')}"),
           ("battery", _v(s, "battery_percent", " %")),
           ("supervisor", str(s.get("supervisor", "?"))),
           ("position", _v(s, "position_ned_m", " m NED")),
           ("velocity", _v(s, "velocity_ned_mps", " m/s NED")),
           ("attitude", _v(s, "attitude_deg", " deg roll/pitch/yaw")),
           ("rover", f"{_v(s, 'rover_position_ned_m', ' m NED')}  v "
                     f"{_v(s, 'rover_velocity_ned_mps', ' m/s')}  mode {_v(s, 'rover_mode')}"),
           ("to rover", f"distance {_v(s, 'distance_to_rover_m', ' m')}  height above it "
                        f"{_v(s, 'height_above_rover_m', ' m')}")]
    if "mocap" in s:
        out.append(("mocap", _mocap(s)))
    if "link" in s:
        ln = s["link"]
        out.append(("link", f"{ln['clients']} client(s), {ln['tcp_clients']} tcp, outs "
                            f"{', '.join(ln['outs']) or 'none'}; {ln['loss_percent']} % of "
                            f"{ln['frames_from_vehicles']} frames lost"))
    out += [("EHGO", f"sigma_rho {_v(s, 'sig_rho', ' m/s^2')}  varsigma_xi "
                     f"{_v(s, 'vsig_xi', ' rad/s^2')}"),
            ("", f"rover v estimate {_v(s, 'rov_vel', ' m/s')}  residual "
                 f"{_v(s, 'ehgo_res', ' m')}")]
    if "security" in s:
        out.append(("security", s["security"]))
    out += [(">", t) for t in s.get("last_messages", [])]
    return out


def format_status(s: dict) -> str:
    """The block ``gcs status`` prints."""
    return "\n".join(f"{label:10s} {text}" if label != ">" else f"  > {text}"
                     for label, text in rows(s))


def format_line(s: dict) -> str:
    """One line per update (``gcs watch`` into a pipe): the time, then the fields."""
    t = time.strftime("%H:%M:%S", time.localtime(s["time"])) + f".{int(s['time'] * 10) % 10}"
    if s.get("system") == "gone":
        return f"{t}  system GONE: {s['reason']}"
    parts = [f"{_v(s, 'mode')} armed {_v(s, 'armed')} {_v(s, 'landed_state')}",
             f"pos {_v(s, 'position_ned_m')}", f"vel {_v(s, 'velocity_ned_mps')}",
             f"rover {_v(s, 'rover_position_ned_m')} v {_v(s, 'rover_velocity_ned_mps')} "
             f"{_v(s, 'rover_mode')}",
             f"dist {_v(s, 'distance_to_rover_m')}", f"sup {s.get('supervisor', '?')}"]
    if "mocap" in s:
        parts.append(f"mocap {_mocap(s)}")
    if s.get("vehicle_time_held"):
        parts.insert(0, "vehicle time held at 0 (seeded: waits for 'gcs mission run')")
    return t + "  " + " | ".join(parts)


class LiveView:
    """Shows snapshots: ``json_lines`` one JSON object a line; ``live`` (watch) a rich
    live view on a terminal, else one plain line per snapshot; neither: the block."""

    def __init__(self, json_lines: bool, live: bool, stream=None):
        self.stream = stream if stream is not None else sys.stdout
        self.json_lines, self.live = json_lines, live
        self._rich = None
        if live and not json_lines and self.stream.isatty():
            from rich.console import Console
            from rich.live import Live
            self._rich = Live(console=Console(file=self.stream), auto_refresh=False,
                              redirect_stdout=False, redirect_stderr=False)
            self._rich.start()

    def show(self, s: dict) -> None:
        if self._rich is not None:
            self._rich.update(render_rich(s), refresh=True)
            return
        if self.json_lines:
            text = json.dumps(s)
        elif self.live:
            text = format_line(s)
        else:
            text = format_status(s)
        self.stream.write(text + "\n")
        self.stream.flush()

    def close(self) -> None:
        if self._rich is not None:
            self._rich.stop()
            self._rich = None


def render_rich(s: dict):
    """The live view: a table of the rows; stale ones dimmed red."""
    from rich.table import Table
    from rich.text import Text
    table = Table(show_header=False, box=None, pad_edge=False)
    table.add_column(style="bold cyan", no_wrap=True)
    table.add_column()
    for label, text in rows(s):
        style = "red dim" if "(stale" in text else ("italic" if label == ">" else
                                                    "bold red" if "GONE" in text else "")
        table.add_row(label, Text(text, style=style))
    stale = s.get("stale_s", {})
    table.caption = ("the system is gone" if s.get("system") == "gone" else
                     f"{len(stale)} stale field(s)" if stale else "all fields fresh") + \
        "  (Ctrl-C quits)"
    return table
