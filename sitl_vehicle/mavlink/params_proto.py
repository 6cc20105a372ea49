"""The MAVLink parameter protocol of the drone (PARAM_REQUEST_LIST / _READ, PARAM_SET,
PARAM_VALUE, PARAM_ERROR), PX4's way: INT32 values packed bytewise into the float
field, PARAM_ERROR for unknown names and refused values (else MAVSDK waits 3 s)."""
from __future__ import annotations

from pymavlink.dialects.v20 import common as M

from sitl_vehicle.mavlink.px4 import pack_int_param, unpack_int_param
from sitl_vehicle.params import BY_NAME, INT, ParamError


def param_id(raw) -> str:
    if isinstance(raw, bytes):
        raw = raw.decode("ascii", "replace")
    return raw.split("\x00", 1)[0].strip()


class ParamServer:
    """``edge``: ``core`` (its ParamStore and set_params), ``say``, ``send_all``."""

    def __init__(self, edge, system_id: int):
        self.edge = edge
        self.system_id = system_id

    @property
    def store(self):
        return self.edge.core.params

    def msg_param_value(self, name: str, index: int | None = None):
        spec, store = BY_NAME[name], self.store
        v = store.values[name]
        if spec.kind == INT:
            val, typ = pack_int_param(int(v)), M.MAV_PARAM_TYPE_INT32
        else:
            val, typ = float(v), M.MAV_PARAM_TYPE_REAL32
        idx = store.index(name) if index is None else index
        return M.MAVLink_param_value_message(name.encode(), val, typ, len(store.names), idx)

    def handle(self, msg, link, addr) -> None:
        typ = msg.get_type()
        if typ == "PARAM_REQUEST_LIST":
            for i, name in enumerate(self.store.names):
                link.send(self.msg_param_value(name, i), addr)
        elif typ == "PARAM_REQUEST_READ":
            self._read(msg, link, addr)
        elif typ == "PARAM_SET":
            self._set(msg, link, addr)

    def _error(self, msg, link, addr, name: str, index: int, code: int) -> None:
        link.send(M.MAVLink_param_error_message(msg.get_srcSystem(), msg.get_srcComponent(),
                                                name[:16].encode(), index, code), addr)

    def _read(self, msg, link, addr) -> None:
        name, names = param_id(msg.param_id), self.store.names
        if msg.param_index >= 0:
            if msg.param_index < len(names):
                link.send(self.msg_param_value(names[msg.param_index]), addr)
                return
            name = f"#{msg.param_index}"
        if name in BY_NAME:
            link.send(self.msg_param_value(name), addr)
        else:
            self._error(msg, link, addr, name, msg.param_index, M.MAV_PARAM_ERROR_DOES_NOT_EXIST)

    def _set(self, msg, link, addr) -> None:
        name = param_id(msg.param_id)
        if name not in BY_NAME:
            self._error(msg, link, addr, name, -1, M.MAV_PARAM_ERROR_DOES_NOT_EXIST)
            self.edge.say(f"param set refused: unknown parameter {name!r}", "warning")
            return
        spec, value = BY_NAME[name], msg.param_value
        try:
            if spec.kind == INT:
                if msg.param_type not in (M.MAV_PARAM_TYPE_INT32, 0):
                    raise ParamError(f"{name} is INT32, got type {msg.param_type}")
                if msg.param_type == M.MAV_PARAM_TYPE_INT32:
                    value = unpack_int_param(value)
            elif msg.param_type not in (M.MAV_PARAM_TYPE_REAL32, 0):
                raise ParamError(f"{name} is REAL32, got type {msg.param_type}")
            self.edge.core.set_params({name: float(value)})  # in force for what comes next
            self.edge.say(f"param {name} = {self.store.values[name]:g}", "info")
        except ParamError as e:
            self._error(msg, link, addr, name, self.store.index(name),
                        M.MAV_PARAM_ERROR_VALUE_OUT_OF_RANGE)
            self.edge.say(f"param set refused: {e}", "warning")
        self.edge.send_all(self.msg_param_value(name))
