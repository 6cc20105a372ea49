"""Third-party clients on a gcs.api Session's vehicle: MAVSDK 4.x (installed with the
``test`` extra; imported only when asked for)."""
from __future__ import annotations

import contextlib
import time

from gcs.common import Timeout


@contextlib.contextmanager
def mavsdk_autopilot(url: str, sysid: int = 1, timeout_s: float = 15.0):
    """(Mavsdk, System) for the autopilot ``sysid`` heard at ``url``
    (``Session.mavsdk_url``: ``udpin://127.0.0.1:14540 + K``), destroyed on the way out.
    Picked by system id: the rover (2) has an autopilot too, and is often discovered
    first. The explicit destroy matters: a Mavsdk left to the interpreter's exit while a
    failed test's traceback still holds its System aborts the whole run. Timeout when
    none is discovered within ``timeout_s`` (wall)."""
    from mavsdk import ComponentType, Configuration, Mavsdk
    m = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    try:
        m.add_any_connection(url)
        t_end = time.monotonic() + timeout_s
        system = None
        while system is None:
            system = next((s for s in m.get_systems() if s.has_autopilot()
                           and s.get_system_id() == sysid), None)
            if system is None and time.monotonic() > t_end:
                raise Timeout(f"MAVSDK found no autopilot {sysid} at {url} within "
                              f"{timeout_s:g} s")
            time.sleep(0.05)
        yield m, system
    finally:
        m.destroy()
