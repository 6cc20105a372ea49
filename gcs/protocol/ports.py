"""The port plan of a system: every port is its base + K for instance K (``--instance
K``, like PX4 SITL's ``-i``), the bases 10 apart, so instances 0-9 never collide; a
port already taken is refused before anything starts, with the instance it belongs to.

| port            | base  | who binds it                                         |
|-----------------|-------|------------------------------------------------------|
| gcs             | 14550 | the link process (the vehicles send to it)            |
| gcs_clients     | 14570 | the link process: gcs commands, MAVSDK/QGC udpout      |
| gcs_tcp         | 5760  | the link process: TCP clients                          |
| api             | 14540 | an API client (MAVSDK udpin://127.0.0.1:14540)         |
| gcs_local       | 18570 | the vehicle's ground-station link                      |
| api_local       | 14580 | the vehicle's API link                                 |
| bridge          | 14560 | the vehicle's motion-capture link (the bridge sends)   |
| rover_gcs_local | 18580 | the rover's ground-station link                        |
| rover_api_local | 14590 | the rover's API link                                   |
| z_drone         | 7450  | zenoh, the vehicle (TCP)                               |
| z_rover         | 7460  | zenoh, the rover (TCP)                                 |
| z_bridge        | 7470  | zenoh, the bridge (TCP)                                |
"""
from __future__ import annotations

import os
import random
import socket

from gcs.common import CliError

INSTANCES = range(10)
BASE_PORTS = {"gcs": 14550, "gcs_clients": 14570, "gcs_tcp": 5760, "api": 14540,
              "gcs_local": 18570, "api_local": 14580, "bridge": 14560,
              "rover_gcs_local": 18580, "rover_api_local": 14590,
              "z_drone": 7450, "z_rover": 7460, "z_bridge": 7470}
TCP_PORTS = ("gcs_tcp", "z_drone", "z_rover", "z_bridge")


def parse_hostport(text: str, what: str) -> tuple[str, int]:
    """'HOST:PORT' (or 'udp:HOST:PORT', 'udpout:HOST:PORT') as an address."""
    body = text
    for prefix in ("udpout:", "udp:"):
        if body.startswith(prefix):
            body = body[len(prefix):]
    host, sep, port = body.rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise ValueError(f"{what} {text!r}: expected udp:HOST:PORT, e.g. udp:127.0.0.1:14551")
    return host, int(port)


def check_instance(k: int) -> int:
    if k not in INSTANCES:
        raise ValueError(f"--instance {k}: an instance is 0 to {INSTANCES[-1]} (each port is "
                         "its base + K, the bases 10 apart)")
    return k


def port_plan(instance: int = 0, offset: int = 0) -> dict[str, int]:
    """The ports of instance K (``offset`` moves the whole plan, for test harnesses)."""
    check_instance(instance)
    ports = {k: v + instance + offset for k, v in BASE_PORTS.items()}
    bad = [k for k, v in ports.items() if not 1024 <= v <= 65535]
    if bad:
        raise ValueError(f"--port-offset {offset}: port {bad[0]} would be {ports[bad[0]]}")
    return ports


def owner(port: int) -> str:
    """Which instance's which port a number is ("gcs of instance 1"), or ''."""
    for name, base in BASE_PORTS.items():
        if 0 <= port - base < len(INSTANCES):
            return f"{name} of instance {port - base}"
    return ""


def _free(port: int, kind: int) -> bool:
    s = socket.socket(socket.AF_INET, kind)
    try:
        if kind == socket.SOCK_STREAM:
            s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        s.bind(("127.0.0.1", port))
        return True
    except OSError:
        return False
    finally:
        s.close()


def check_free(ports: dict[str, int], instance: int) -> None:
    """Refuse, naming the port and whose it is, when any port of the plan is taken."""
    for name, p in ports.items():
        kind = socket.SOCK_STREAM if name in TCP_PORTS else socket.SOCK_DGRAM
        if not _free(p, kind):
            who = owner(p)
            hint = f" ({who}: is that system up? 'gcs --instance {who.split()[-1]} status')" \
                if who and not who.endswith(f"instance {instance}") else ""
            raise CliError(f"port {p} ({name} of instance {instance}) is in use{hint}; "
                           f"choose another --instance (0-{INSTANCES[-1]}) or stop what "
                           "holds it")


# free_offset's shifts: above every unshifted plan (18599 - 5760 < 13000, so no instance
# 0-9 of a user's system overlaps) and below the kernel's ephemeral ports (32768 on Linux,
# where bind(port 0) draws from: 18590 + 14170 < 32768)
OFFSETS = range(13000, 14170)


def _worker_residue() -> int | None:
    """Under pytest-xdist (PYTEST_XDIST_WORKER=gwN): N mod 10, else None. The bases are
    all multiples of 10, so two plans whose shifts differ mod 10 share no port: each
    worker takes its own residue, and workers' systems never collide, even between one's
    check and its bind."""
    w = os.environ.get("PYTEST_XDIST_WORKER", "")
    return int(w[2:]) % 10 if w.startswith("gw") and w[2:].isdigit() else None


def free_offset(tries: int = 200) -> int:
    """A shift of the whole plan under which every port is free (for test harnesses
    and benchmarks that run systems beside a user's: ``gcs up --port-offset N``)."""
    res = _worker_residue()
    choices = [o for o in OFFSETS if res is None or o % 10 == res]
    for _ in range(tries):
        off = random.choice(choices)
        if all(_free(p + off, kind) for p in BASE_PORTS.values()
               for kind in (socket.SOCK_DGRAM, socket.SOCK_STREAM)):
            return off
    raise RuntimeError("no free block of ports")
