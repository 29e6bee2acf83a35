"""The MAVLink parameter protocol over a :class:`sitl.params.ParamStore`.

PARAM_REQUEST_LIST queues every value for the asking peer, sent in paced bursts by the
server; PARAM_REQUEST_READ answers one value by name or index; PARAM_SET validates, sets
and echoes. Integer parameters travel as MAV_PARAM_TYPE_INT32 with the value cast to a
float (ArduPilot's "C cast" encoding, what MAVProxy and QGroundControl expect from
ArduPilot), the others as MAV_PARAM_TYPE_REAL32. :func:`pack_params` writes the packed
``param.pck`` file served over MAVLink FTP.
"""

from __future__ import annotations

import math
import struct
from typing import Any

import numpy as np

from sitl.link import mav
from sitl.link.mav import mavlink
from sitl.params import Param, ParamStore

M = mavlink

#: param_type values a PARAM_SET may carry for an integer parameter; a float parameter
#: takes REAL32 only. 64-bit types are refused: the value field is a float32.
INT_TYPES = frozenset(
    {
        M.MAV_PARAM_TYPE_UINT8,
        M.MAV_PARAM_TYPE_INT8,
        M.MAV_PARAM_TYPE_UINT16,
        M.MAV_PARAM_TYPE_INT16,
        M.MAV_PARAM_TYPE_UINT32,
        M.MAV_PARAM_TYPE_INT32,
    }
)

PCK_MAGIC = 0x671B
PCK_MAGIC_DEFAULTS = 0x671C
_PCK_INT32 = 3  # ArduPilot's AP_PARAM_INT32
_PCK_FLOAT = 4  # AP_PARAM_FLOAT


def wire_type(p: Param) -> int:
    """MAV_PARAM_TYPE a parameter is sent with."""
    return M.MAV_PARAM_TYPE_INT32 if p.integer else M.MAV_PARAM_TYPE_REAL32


def from_float32(value: float) -> float:
    """The decimal value a float32 on the wire stands for.

    A ground station setting 0.1 sends the float32 nearest 0.1 (0.100000001...), which
    would fail a range check against 0.1; the shortest decimal that rounds to the same
    float32 is what the user typed.
    """
    if not math.isfinite(value):
        return value
    with np.errstate(over="ignore"):
        f32 = np.float32(value)
    return float(str(f32))


def param_value_msg(store: ParamStore, name: str) -> Any:
    """PARAM_VALUE for one parameter."""
    p = store.by_name[name]
    return M.MAVLink_param_value_message(
        name.encode(), float(store[name]), wire_type(p), len(store), store.index[name]
    )


class ParamService:
    """Answers the parameter messages of every peer.

    Parameters
    ----------
    link : sitl.link.server.Server
        Gives ``vehicle``, ``counters``, ``statustext`` and ``broadcast``.
    """

    def __init__(self, link: Any) -> None:
        self.link = link
        self.store: ParamStore = link.vehicle.params
        # Every accepted change, whoever made it, is announced to all peers as ArduPilot
        # does, so several ground stations keep the same view.
        self.store.on_change(self._changed)

    def _changed(self, name: str, value: float) -> None:
        try:
            self.link.broadcast(param_value_msg(self.store, name))
        except Exception:
            self.link.counters.handler_errors += 1

    def handle(self, peer: Any, m: Any) -> None:
        """Handle one PARAM_* message from ``peer``."""
        mid = m.get_msgId()
        if not mav.targets_us(m.target_system, m.target_component):
            self.link.counters.wrong_target += 1
            return
        if mid == M.MAVLINK_MSG_ID_PARAM_REQUEST_LIST:
            peer.param_queue.clear()
            peer.param_queue.extend(range(len(self.store)))
        elif mid == M.MAVLINK_MSG_ID_PARAM_REQUEST_READ:
            self._read(peer, m)
        elif mid == M.MAVLINK_MSG_ID_PARAM_SET:
            self._set(peer, m)

    def _read(self, peer: Any, m: Any) -> None:
        if m.param_index >= 0:
            if m.param_index >= len(self.store):
                self.link.counters.bad_values += 1
                return
            name = self.store.decl[m.param_index].name
        else:
            name = mav.text_field(m.param_id)
            if name not in self.store.by_name:
                return  # as ArduPilot: unknown names are not answered
        peer.send(param_value_msg(self.store, name))

    def _set(self, peer: Any, m: Any) -> None:
        name = mav.text_field(m.param_id)
        p = self.store.by_name.get(name)
        if p is None:
            self.link.counters.bad_values += 1
            self.link.statustext(f"PARAM_SET: unknown parameter {name}", peer=peer)
            return
        ptype = m.param_type
        if ptype == M.MAV_PARAM_TYPE_REAL32 or (p.integer and ptype in INT_TYPES):
            reason = self.store.set(name, from_float32(float(m.param_value)))
        elif ptype in INT_TYPES:
            reason = f"{name}: float parameter, got int type {ptype}"
        else:
            reason = f"{name}: bad param_type {ptype}"
        if reason is not None:
            self.link.counters.bad_values += 1
            self.link.statustext(reason, peer=peer)
            peer.send(param_value_msg(self.store, name))

    def service(self, peer: Any, budget: int) -> int:
        """Send up to ``budget`` queued PARAM_VALUEs to ``peer``; returns how many."""
        q = peer.param_queue
        n = 0
        decl = self.store.decl
        while q and n < budget:
            i = q.popleft()
            if i < len(decl):
                peer.send(param_value_msg(self.store, decl[i].name))
                n += 1
        return n


def pack_params(
    store: ParamStore, with_defaults: bool = False, start: int = 0, count: int | None = None
) -> bytes:
    """ArduPilot's packed parameter file (``@PARAM/param.pck``).

    A 6-byte header (magic, parameters in the file, parameters in total) then one entry
    per parameter: a type byte (low nibble 3 int32 or 4 float; high nibble flag 1 = a
    default follows), a length byte (high nibble: name bytes stored − 1, low nibble:
    bytes shared with the previous name), the name bytes not shared, the value and, with
    ``with_defaults``, the default when it differs from the value.
    """
    decl = store.decl[start : None if count is None else start + count]
    out = bytearray(
        struct.pack(
            "<HHH", PCK_MAGIC_DEFAULTS if with_defaults else PCK_MAGIC, len(decl), len(store)
        )
    )
    last = b""
    for p in decl:
        name = p.name.encode()
        common = 0
        limit = min(len(last), len(name) - 1, 15)
        while common < limit and name[common] == last[common]:
            common += 1
        rest = name[common:]
        value = store[p.name]
        fmt, ptype = ("<i", _PCK_INT32) if p.integer else ("<f", _PCK_FLOAT)
        has_default = with_defaults and float(p.default) != value
        out.append(ptype | (0x10 if has_default else 0))
        out.append(((len(rest) - 1) << 4) | common)
        out += rest
        out += struct.pack(fmt, int(value) if p.integer else value)
        if has_default:
            out += struct.pack(fmt, int(p.default) if p.integer else float(p.default))
        last = name
    return bytes(out)
