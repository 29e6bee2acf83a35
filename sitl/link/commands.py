"""COMMAND_LONG / COMMAND_INT, SET_MODE, RC overrides and MANUAL_CONTROL.

Every command addressed to the autopilot is answered with a COMMAND_ACK; unknown ones
with MAV_RESULT_UNSUPPORTED. Entering mode SYSTEMID (25) starts the onboard excitation
from the SID_* parameters (:meth:`sitl.vehicle.Vehicle.start_excitation`); leaving it
for another mode stops the excitation. SET_MODE is acknowledged like ArduPilot does,
with a COMMAND_ACK whose ``command`` is the SET_MODE message id (11).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

from sitl.link import mav
from sitl.link.mav import mavlink

M = mavlink

ACCEPTED = M.MAV_RESULT_ACCEPTED
DENIED = M.MAV_RESULT_DENIED
FAILED = M.MAV_RESULT_FAILED
UNSUPPORTED = M.MAV_RESULT_UNSUPPORTED
TEMP_REJECTED = M.MAV_RESULT_TEMPORARILY_REJECTED

SYSTEMID = 25
N_RC = 18


class CommandService:
    """Executes commands and pilot input from every peer.

    Parameters
    ----------
    link : sitl.link.server.Server
        Gives ``vehicle``, ``counters``, ``statustext``, ``builder`` and ``params``.
    """

    def __init__(self, link: Any) -> None:
        self.link = link
        self._handlers: dict[int, Callable[[Any, tuple[float, ...]], int]] = {
            M.MAV_CMD_COMPONENT_ARM_DISARM: self._arm_disarm,
            M.MAV_CMD_DO_SET_MODE: self._do_set_mode,
            M.MAV_CMD_SET_MESSAGE_INTERVAL: self._set_message_interval,
            M.MAV_CMD_GET_MESSAGE_INTERVAL: self._get_message_interval,
            M.MAV_CMD_REQUEST_MESSAGE: self._request_message,
            M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: self._request_capabilities,
            M.MAV_CMD_PREFLIGHT_STORAGE: self._preflight_storage,
        }

    @property
    def v(self) -> Any:
        return self.link.vehicle

    # -- commands --------------------------------------------------------------------

    def handle_command(self, peer: Any, m: Any) -> None:
        """COMMAND_LONG or COMMAND_INT: run it and send the COMMAND_ACK."""
        if not mav.targets_us(m.target_system, m.target_component):
            self.link.counters.wrong_target += 1
            return
        if m.get_msgId() == M.MAVLINK_MSG_ID_COMMAND_INT:
            # x and y are scaled integers there; none of the commands served uses them.
            args = (m.param1, m.param2, m.param3, m.param4, float(m.x), float(m.y), m.z)
        else:
            args = (m.param1, m.param2, m.param3, m.param4, m.param5, m.param6, m.param7)
        handler = self._handlers.get(m.command)
        if handler is None:
            result = UNSUPPORTED
        else:
            self._peer = peer
            result = handler(peer, args)
        peer.send(
            M.MAVLink_command_ack_message(
                m.command, result, 0, 0, m.get_srcSystem(), m.get_srcComponent()
            )
        )

    def _refused(self, text: str, result: int = FAILED) -> int:
        self.link.statustext(text, mav.SEV_WARNING, self._peer)
        return result

    def _arm_disarm(self, peer: Any, a: tuple[float, ...]) -> int:
        if not (math.isfinite(a[0]) and math.isfinite(a[1])):
            self.link.counters.bad_values += 1
            return DENIED
        force = round(a[1]) == mav.FORCE_MAGIC
        if a[0] == 1:
            why = self.v.arm(force=force)
        elif a[0] == 0:
            why = self.v.disarm(force=force)
        else:
            self.link.counters.bad_values += 1
            return DENIED
        if why is None:
            return ACCEPTED
        # The vehicle announces pre-arm failures itself; say the others here.
        if not why.startswith("PreArm"):
            self.link.statustext(why, mav.SEV_WARNING, peer)
        return FAILED

    def set_mode(self, num: int) -> str | None:
        """Change mode; SYSTEMID starts the excitation, leaving it stops it."""
        v = self.v
        if num == SYSTEMID:
            return v.start_excitation()
        if v.mode == SYSTEMID and num != SYSTEMID:
            v.stop_excitation()
            if v.mode == num:
                return None
        return v.set_mode(num)

    def _do_set_mode(self, peer: Any, a: tuple[float, ...]) -> int:
        if not (math.isfinite(a[0]) and math.isfinite(a[1])):
            self.link.counters.bad_values += 1
            return DENIED
        if not int(a[0]) & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            return self._refused("Mode change refused: custom mode flag not set", DENIED)
        why = self.set_mode(int(a[1]))
        return ACCEPTED if why is None else self._refused(f"Mode change refused: {why}")

    def _set_message_interval(self, peer: Any, a: tuple[float, ...]) -> int:
        if not (math.isfinite(a[0]) and math.isfinite(a[1])):
            self.link.counters.bad_values += 1
            return DENIED
        ok = peer.streams.set_interval(int(a[0]), a[1], self.v.time_us)
        return ACCEPTED if ok else FAILED

    def _get_message_interval(self, peer: Any, a: tuple[float, ...]) -> int:
        msg_id = int(a[0]) if math.isfinite(a[0]) else -1
        if msg_id not in peer.streams.interval_us:
            return FAILED
        interval = peer.streams.interval_us[msg_id]
        peer.send(M.MAVLink_message_interval_message(msg_id, interval if interval else -1))
        return ACCEPTED

    def _send_now(self, peer: Any, msg_id: int) -> int:
        if not self.link.builder.can_build(msg_id):
            return FAILED
        msgs = self.link.builder.build(msg_id)
        for msg in msgs:
            peer.send(msg)
        return ACCEPTED if msgs else FAILED

    def _request_message(self, peer: Any, a: tuple[float, ...]) -> int:
        if not math.isfinite(a[0]):
            self.link.counters.bad_values += 1
            return DENIED
        return self._send_now(peer, int(a[0]))

    def _request_capabilities(self, peer: Any, a: tuple[float, ...]) -> int:
        return self._send_now(peer, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION)

    def _preflight_storage(self, peer: Any, a: tuple[float, ...]) -> int:
        """param1: 0 reload parameters from storage, 1 save (values persist on every
        accepted change already), 2 reset to defaults. Refused while armed."""
        if self.v.armed:
            return self._refused("Storage command refused: disarm first", TEMP_REJECTED)
        action = a[0]
        store = self.v.params
        if action == 0:
            if store.path is None:
                return ACCEPTED
            from sitl.params import ParamStore

            fresh = ParamStore(store.path, store.decl)
            if fresh.load_error:
                return self._refused(fresh.load_error)
            changed = {k: v for k, v in fresh.values.items() if store[k] != v}
            store.update(changed)
            return ACCEPTED
        if action == 1:
            store.save()
            return ACCEPTED
        if action == 2:
            defaults = {p.name: float(p.default) for p in store.decl}
            store.update({k: v for k, v in defaults.items() if store[k] != v})
            self.link.statustext("Parameters reset to defaults", mav.SEV_NOTICE)
            return ACCEPTED
        self.link.counters.bad_values += 1
        return DENIED

    # -- SET_MODE message ------------------------------------------------------------

    def handle_set_mode(self, peer: Any, m: Any) -> None:
        """SET_MODE: like DO_SET_MODE, acknowledged with command = 11."""
        if m.target_system not in (0, mav.SYSID):
            self.link.counters.wrong_target += 1
            return
        self._peer = peer
        result = self._do_set_mode(peer, (float(m.base_mode), float(m.custom_mode)))
        peer.send(
            M.MAVLink_command_ack_message(
                M.MAVLINK_MSG_ID_SET_MODE, result, 0, 0, m.get_srcSystem(), m.get_srcComponent()
            )
        )

    # -- pilot input -----------------------------------------------------------------

    def from_my_gcs(self, m: Any) -> bool:
        """True when ``m`` comes from the vehicle's ground station (``SYSID_MYGCS``)."""
        return m.get_srcSystem() == int(self.v.params["SYSID_MYGCS"])

    def handle_rc_override(self, peer: Any, m: Any) -> None:
        """RC_CHANNELS_OVERRIDE, only when addressed to this system.

        Applied at once, at most one per control period and peer (see below).
        Channels 1–8: 0 releases, UINT16_MAX leaves the channel as it is. Channels 9–18
        are a MAVLink 2 extension where 0 also means "leave" (a MAVLink 1 sender or a
        truncated payload leaves them at 0). Other values outside 800–2200 µs are
        refused (counted) and leave the channel as it is.
        """
        if m.target_system != mav.SYSID:
            self.link.counters.wrong_target += 1
            return
        if not self.from_my_gcs(m):
            self.link.counters.not_my_gcs += 1
            return
        chans = [getattr(m, f"chan{i}_raw") for i in range(1, N_RC + 1)]
        out = []
        bad = False
        for i, c in enumerate(chans):
            if c == mav.UINT16_MAX or (c == 0 and i >= 8):
                out.append(mav.UINT16_MAX)
            elif c == 0 or 800 <= c <= 2200:
                out.append(int(c))
            else:
                bad = True
                out.append(mav.UINT16_MAX)
        if bad:
            self.link.counters.bad_values += 1
        if peer.rc_step == self.v.time_us:
            # A second override within one control period would overwrite the first
            # before the vehicle flew it: hold it for the next period (one held at most,
            # a newer one replaces it), so overrides sent at up to the control rate are
            # all applied, in order, even when the network bunches them.
            peer.rc_held = out
            return
        peer.rc_step = self.v.time_us
        self._override(peer, out)

    def _override(self, peer: Any, chans: list[int]) -> None:
        if not self.v.set_rc_override(chans, peer.addr):
            self.link.counters.bad_values += 1

    def apply_held(self, peers: Any) -> None:
        """Apply the override each peer had held back (call before polling input)."""
        for peer in peers:
            if peer.rc_held is not None:
                self._override(peer, peer.rc_held)
                peer.rc_held = None
                peer.rc_step = self.v.time_us

    def handle_manual_control(self, peer: Any, m: Any) -> None:
        """MANUAL_CONTROL: x pitch, y roll, r yaw (−1000…1000), z throttle (0…1000).

        Only when addressed to this system; out-of-range values refuse the message.
        """
        if m.target != mav.SYSID:
            self.link.counters.wrong_target += 1
            return
        if not self.from_my_gcs(m):
            self.link.counters.not_my_gcs += 1
            return
        vals = (m.x, m.y, m.z, m.r)
        # int16 fields; 0x7FFF marks an axis as unused in the MAVLink definition. A value
        # outside the documented range is a broken sender: refuse the whole message
        # rather than fly a clamped guess.
        limits = ((-1000, 1000), (-1000, 1000), (0, 1000), (-1000, 1000))
        if any(v != 0x7FFF and not lo <= v <= hi for v, (lo, hi) in zip(vals, limits, strict=True)):
            self.link.counters.bad_values += 1
            return
        x, y, z, r = (0 if v == 0x7FFF else v for v in vals)
        if not self.v.manual_control(x, y, z, r, peer.addr):
            self.link.counters.bad_values += 1
