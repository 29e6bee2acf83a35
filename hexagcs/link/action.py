"""Commands: COMMAND_LONG with COMMAND_ACK, retries and the vehicle's reason on refusal.

:meth:`Action.command_long` returns the MAV_RESULT of the acknowledgement; the helpers
(arm, disarm, set_mode, ...) raise :class:`~hexagcs.errors.RefusedError` when the vehicle
refuses, with the STATUSTEXT it sent about it (ArduPilot explains refusals that way, e.g.
``PreArm: throttle too high``), and :class:`~hexagcs.errors.NoVehicleError` when no
acknowledgement comes after every retry.
"""

from __future__ import annotations

import asyncio
from collections.abc import Callable, Sequence

from hexagcs.errors import NoVehicleError, RefusedError, UsageError
from hexagcs.link.connection import MavConnection
from hexagcs.link.mav import (
    COPTER_MODES,
    FORCE_MAGIC,
    RESULT_NAMES,
    M,
    command_name,
)
from hexagcs.link.telemetry import (
    PATIENCE_CEILING_FACTOR,
    PATIENCE_CEILING_S,
    StatusText,
    Telemetry,
)

ACCEPTED = M.MAV_RESULT_ACCEPTED
IN_PROGRESS = M.MAV_RESULT_IN_PROGRESS
#: How long to wait after a refusal for the STATUSTEXT that explains it.
REASON_WAIT_S = 0.3


def reason_from(texts: Sequence[StatusText]) -> str:
    """The explanation among STATUSTEXTs: warnings and worse first, joined by "; "."""
    serious = [t.text for t in texts if t.severity <= M.MAV_SEVERITY_WARNING]
    chosen = serious or [t.text for t in texts]
    return "; ".join(dict.fromkeys(chosen))


class Action:
    """Commands to one vehicle.

    Parameters
    ----------
    conn : MavConnection
        The link.
    telemetry : Telemetry
        Its state (target ids, STATUSTEXTs, mode and armed state for confirmation).
    """

    def __init__(self, conn: MavConnection, telemetry: Telemetry) -> None:
        self.conn = conn
        self.tm = telemetry
        self._locks: dict[int, asyncio.Lock] = {}
        #: custom_mode → DO_SET_MODE parameters (the autopilot's profile sets it).
        self.mode_command: Callable[[int], Sequence[float]] = _custom_mode_command

    async def command_long(
        self,
        command: int,
        params: Sequence[float] = (),
        *,
        timeout: float = 1.0,
        retries: int = 5,
    ) -> int:
        """Send COMMAND_LONG ``command`` with up to 7 ``params``; return the ACK's result.

        Re-sent (``confirmation`` counting up) after ``timeout`` seconds without an ACK,
        ``retries`` times in all. A result IN_PROGRESS waits on for the final one. Five
        tries: on a loaded two-core machine a SITL at --speedup 20 and a ground station
        whose event loop also draws a terminal UI went more than three seconds without an
        answer to DO_SET_MODE.

        Raises
        ------
        NoVehicleError
            When no COMMAND_ACK arrives after every try.
        SigningError
            When no COMMAND_ACK arrives and the vehicle signs its frames while we do not,
            or with another key (after two tries: the vehicle drops what we send).
        """
        p = [float(x) for x in params] + [0.0] * (7 - len(params))
        if len(p) != 7:
            raise UsageError(f"command_long takes at most 7 parameters, got {len(params)}")
        lock = self._locks.setdefault(command, asyncio.Lock())
        tm = self.tm

        def is_ack(m) -> bool:
            return m.command == command and m.get_srcSystem() == tm.target_system

        # After ``retries`` tries a vehicle slower than real time (whose clock has not
        # yet run ``retries * timeout`` since the first) is asked again until it has.
        waited = tm.patience(max(1, retries) * timeout)
        async with lock:
            tries = 0
            while tries < max(1, retries) or not waited():
                if tries >= 2 and self.conn.signing.refusal() is not None:
                    break  # the vehicle drops what we send; more tries will not help
                self.conn.send(
                    M.MAVLink_command_long_message(
                        tm.target_system, tm.target_component, command, min(tries, 255), *p
                    )
                )
                tries += 1
                ack = await self.conn.wait_message(is_ack, timeout, types=("COMMAND_ACK",))
                while ack is not None and ack.result == IN_PROGRESS:
                    ack = await self.conn.wait_message(is_ack, 10 * timeout, types=("COMMAND_ACK",))
                if ack is not None:
                    return int(ack.result)
        raise self.conn.no_answer(
            f"no answer to {command_name(command)} after {tries} tries ({timeout:g} s each)"
        )

    async def command_checked(
        self, command: int, params: Sequence[float] = (), what: str = "", **kw: float
    ) -> None:
        """Like :meth:`command_long`, raising :class:`RefusedError` unless ACCEPTED."""
        seq = self.tm.text_seq
        result = await self.command_long(command, params, **kw)
        if result == ACCEPTED:
            return
        await self._refused(what or command_name(command), result, seq)

    async def _refused(self, what: str, result: int, seq: int) -> None:
        texts = self.tm.texts_since(seq)
        if not texts:
            try:
                await self.tm.wait_for(lambda t: t.text_seq > seq, REASON_WAIT_S)
            except TimeoutError:
                pass
            texts = self.tm.texts_since(seq)
        reason = reason_from(texts)
        name = RESULT_NAMES.get(result, str(result))
        raise RefusedError(f"{what} refused ({name})" + (f": {reason}" if reason else ""))

    async def arm(self, force: bool = False, timeout: float = 3.0) -> None:
        """Arm (``force`` skips the pre-arm checks) and wait for the armed HEARTBEAT."""
        seq = self.tm.text_seq
        await self.command_checked(
            M.MAV_CMD_COMPONENT_ARM_DISARM, (1, FORCE_MAGIC if force else 0), "arm"
        )
        await self._confirm(lambda t: t.armed, timeout, "armed", seq)

    async def disarm(self, force: bool = False, timeout: float = 3.0) -> None:
        """Disarm (``force`` also in flight) and wait for the disarmed HEARTBEAT."""
        await self.command_checked(
            M.MAV_CMD_COMPONENT_ARM_DISARM, (0, FORCE_MAGIC if force else 0), "disarm"
        )
        await self._confirm(lambda t: not t.armed, timeout, "disarmed")

    async def set_mode(self, mode: str | int, timeout: float = 3.0) -> int:
        """Change flight mode by name (``"ALT_HOLD"``) or number; returns it.

        Names are those of the vehicle's autopilot (``telemetry.modes``).

        Raises
        ------
        UsageError
            For a name that is not one of the autopilot's modes.
        RefusedError
            When the vehicle refuses (with its reason).
        """
        number = mode_number(mode, self.tm.modes)
        label = self.tm.mode_label(number)
        await self.command_checked(
            M.MAV_CMD_DO_SET_MODE, self.mode_command(number), f"mode {label}"
        )
        await self._confirm(lambda t: t.custom_mode == number, timeout, f"in {label}")
        return number

    async def request_message(self, msg_id: int) -> int:
        """MAV_CMD_REQUEST_MESSAGE: have the vehicle send ``msg_id`` once; the result."""
        return await self.command_long(M.MAV_CMD_REQUEST_MESSAGE, (msg_id,))

    async def set_message_interval(self, msg_id: int, rate_hz: float) -> int:
        """MAV_CMD_SET_MESSAGE_INTERVAL at ``rate_hz`` (0 stops, < 0 default); the result."""
        if rate_hz > 0:
            interval = 1e6 / rate_hz
        else:
            interval = -1.0 if rate_hz == 0 else 0.0
        return await self.command_long(M.MAV_CMD_SET_MESSAGE_INTERVAL, (msg_id, interval))

    async def _confirm(self, pred, timeout: float, state: str, seq: int | None = None) -> None:
        # The new state shows in the vehicle's next HEARTBEAT, sent once a second of its
        # own time. A vehicle that runs slower than real time (a SITL on a loaded machine)
        # gets ``timeout`` of its own time as well as of wall time; one that has stopped
        # talking fails after a wall-clock ceiling.
        tm = self.tm
        waited = tm.patience(timeout)
        try:
            await tm.wait_for(
                lambda t: pred(t) or waited(),
                PATIENCE_CEILING_FACTOR * timeout + PATIENCE_CEILING_S,
            )
        except TimeoutError:
            pass
        if not pred(tm):
            # A vehicle can arm and disarm again between two HEARTBEATs (a failsafe on the
            # ground): what it said since the command tells.
            said = reason_from(tm.texts_since(seq)) if seq is not None else ""
            raise NoVehicleError(
                f"command accepted but the vehicle did not report {state} within {timeout:g} s"
                + (f" (it said: {said})" if said else "")
            )


def _custom_mode_command(number: int) -> tuple[float, ...]:
    return (float(M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED), float(number))


def mode_number(mode: str | int, modes: dict[str, int] = COPTER_MODES) -> int:
    """custom_mode of a name (any case) or number in the table ``modes``."""
    if isinstance(mode, int):
        return mode
    text = str(mode).strip().upper()
    if text.isdigit():
        return int(text)
    if text not in modes:
        raise UsageError(f"unknown mode {mode!r}; known: {', '.join(sorted(modes))}")
    return modes[text]
