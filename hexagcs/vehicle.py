"""One vehicle over MAVLink: connect, then telemetry, actions, parameters, RC, logs.

Shaped like MAVSDK-Python, one object per protocol::

    vehicle = await connect("udpout:127.0.0.1:14560")
    print(vehicle.telemetry.mode_name, vehicle.telemetry.attitude.roll)
    await vehicle.action.arm()
    await vehicle.param.set("ATC_RAT_RLL_P", 0.15)
    await vehicle.close()

Everything runs on the asyncio event loop (a datagram endpoint feeds the parser; nothing
blocks), so a Textual UI or a campaign runner can share the loop. :func:`run_sync` runs
a coroutine against a vehicle for synchronous callers such as the command line.
"""

from __future__ import annotations

import asyncio
import contextlib
import os
import secrets
import signal
import time
from collections.abc import Awaitable, Callable, Iterable
from typing import Any, TypeVar

from hexagcs.autopilots import Generic, Profile, ReadyState, attach, identify
from hexagcs.errors import HexaError, NoVehicleError, RefusedError, SigningError
from hexagcs.link import signing
from hexagcs.link.action import Action
from hexagcs.link.address import parse_address
from hexagcs.link.connection import Listener, MavConnection, Subscription
from hexagcs.link.ftp import FtpClient
from hexagcs.link.mav import GCS_COMPID, GCS_SYSID, M
from hexagcs.link.telemetry import Telemetry
from hexagcs.link.transport import open_transport
from hexagcs.localsitl import LocalSitl
from hexagcs.logs import Logs
from hexagcs.params import Params
from hexagcs.rc import Manual
from hexagcs.tlog import TlogWriter

T = TypeVar("T")

HEARTBEAT_PERIOD_S = 1.0
#: While waiting for the vehicle our heartbeat goes out faster, so that a vehicle that
#: only answers those who spoke first (``udpout``) is found quickly even if one is lost.
DISCOVERY_PERIOD_S = 0.25
#: Wall seconds to wait for pre-arm checks to pass (a GPS fix and the EKF take a while).
READY_TIMEOUT_S = 60.0
#: Vehicle seconds between the arming throttle sent and the arm command.
ARM_STICK_SETTLE_S = 0.2
#: MANUAL_CONTROL per wall second while arming: PX4 wants more than 2 Hz (its
#: COM_RC_LOSS_T is 0.5 s).
MANUAL_CONTROL_HZ = 20.0
# Vehicle seconds between tries of an arming refusal that passes by itself
# (Profile.transient_arm_refusals).
TRANSIENT_REFUSAL_RETRY_S = 1.0
#: How long a rebooted vehicle may take to report again (wall seconds).
REBOOT_TIMEOUT_S = 60.0


class Vehicle:
    """A connected vehicle; make one with :func:`connect`.

    Attributes
    ----------
    telemetry : hexagcs.link.telemetry.Telemetry
        Latest state; ``await telemetry.wait_for(pred, timeout)``.
    action : hexagcs.link.action.Action
        Arm, disarm, mode, COMMAND_LONG.
    param : hexagcs.params.Params
        Parameters: fetch, get, set with verification, files, upload.
    manual : hexagcs.rc.Manual
        RC override: stick model and streamer.
    logs : hexagcs.logs.Logs
        Onboard logs: list, download, erase.
    ftp : hexagcs.link.ftp.FtpClient
        MAVLink FTP.
    conn : hexagcs.link.connection.MavConnection
        The link itself (send any message, statistics).
    sitl : LocalSitl or None
        The local vehicle started for this connection, stopped by :meth:`close`.
    profile : hexagcs.autopilots.Profile
        What differs on this vehicle's autopilot (modes, streams, arming, RC channels,
        System ID, rate-controller parameters); :func:`connect` identifies it.
    """

    def __init__(
        self,
        conn: MavConnection,
        target_system: int,
        target_component: int,
        sitl: LocalSitl | None = None,
    ) -> None:
        self.conn = conn
        self.sitl = sitl
        self.telemetry = Telemetry(conn, target_system, target_component)
        self.action = Action(conn, self.telemetry)
        self.ftp = FtpClient(conn, self.telemetry)
        self.param = Params(conn, self.telemetry, self.ftp)
        self.manual = Manual(conn, self.telemetry)
        self.logs = Logs(conn, self.telemetry, self.ftp)
        self.profile: Profile = Generic()
        self._heartbeat_task: asyncio.Task | None = None
        self._closed = False

    @property
    def target_system(self) -> int:
        return self.telemetry.target_system

    @property
    def target_component(self) -> int:
        return self.telemetry.target_component

    def subscribe(self, callback: Listener, types: Iterable[str] | None = None) -> Subscription:
        """Call ``callback(msg)`` for every message (or those of ``types``) received.

        See :meth:`hexagcs.link.connection.MavConnection.subscribe`.
        """
        return self.conn.subscribe(callback, types)

    def send(self, msg: Any) -> None:
        """Send any pymavlink message (packed with our ids and sequence)."""
        self.conn.send(msg)

    async def commands_accepted(self, timeout: float = 1.0, tries: int = 2) -> bool:
        """Whether the vehicle answers our commands (a MAV_CMD_REQUEST_MESSAGE for its
        HEARTBEAT); False when it ignores them, e.g. for want of the right signing key."""
        try:
            await self.action.command_long(
                M.MAV_CMD_REQUEST_MESSAGE,
                (M.MAVLINK_MSG_ID_HEARTBEAT,),
                timeout=timeout,
                retries=tries,
            )
        except HexaError:
            return False
        return True

    async def setup_signing(self, key: bytes | None, tries: int = 3) -> None:
        """Give the vehicle a signing key (SETUP_SIGNING) and sign with it from now on.

        As MAVProxy's ``signing setup``: SETUP_SIGNING carries ``key`` and the time, and
        goes out signed with the key we sign with now (a vehicle with a key takes it only
        so). None, or 32 zero bytes, removes signing (``signing remove``: zero key and
        timestamp). Confirmed by a command the vehicle answers once we sign with the new
        key; SETUP_SIGNING is sent again when not (``tries`` times in all).

        Raises
        ------
        SigningError
            When the vehicle does not answer commands signed with the new key.
        """
        new = key if key is not None and any(key) else None
        if new is not None and len(new) != 32:
            raise ValueError("a MAVLink signing key has 32 bytes")
        old = self.conn.signing.key
        msg = M.MAVLink_setup_signing_message(
            self.target_system,
            self.target_component,
            list(new if new is not None else bytes(32)),
            0 if new is None else signing.now_timestamp(),
        )
        for _ in range(max(1, tries)):
            self.conn.sign_with(old)
            self.conn.send(msg)
            self.conn.sign_with(new)
            if await self.commands_accepted():
                return
        self.conn.sign_with(old)
        what = "signing removal" if new is None else "the new signing key"
        raise SigningError(
            f"the vehicle did not take {what}: it ignored commands signed with it after "
            f"{max(1, tries)} SETUP_SIGNING (if it has a key, give that one with "
            "--signing-key-file)"
        )

    async def wait_ready(
        self, timeout: float = READY_TIMEOUT_S, progress: Callable[[ReadyState], None] | None = None
    ) -> ReadyState:
        """Wait until the autopilot's pre-arm checks pass (as its profile reads them).

        ``progress(state)`` is called whenever what still fails changes.

        Raises
        ------
        RefusedError
            When they still fail after ``timeout`` wall seconds, saying what fails.
        """
        shown: list[tuple[str, ...]] = []

        def ready(tm: Telemetry) -> bool:
            state = self.profile.ready_state(tm)
            if progress is not None and (not shown or shown[-1] != state.problems):
                shown.append(state.problems)
                progress(state)
            return state.ready

        try:
            await self.telemetry.wait_for(ready, timeout)
        except TimeoutError:
            state = self.profile.ready_state(self.telemetry)
            why = "; ".join(state.problems) or "not ready"
            raise RefusedError(f"pre-arm checks still fail after {timeout:g} s: {why}") from None
        return self.profile.ready_state(self.telemetry)

    async def arm(
        self,
        force: bool = False,
        ready_timeout: float = READY_TIMEOUT_S,
        progress: Callable[[ReadyState], None] | None = None,
    ) -> None:
        """Arm as the autopilot wants it: sticks at its arming throttle (when hexagcs
        streams them), pre-arm checks passed (unless ``force``), then the command."""
        if not self.manual.running and self.manual.protocol == "manual_control":
            # An autopilot whose sticks are MANUAL_CONTROL (PX4) counts them as its RC
            # receiver: without the stream it refuses to arm in a stick mode. It runs on
            # until the vehicle is closed; then the vehicle's manual-control loss
            # failsafe acts (see hexagcs.autopilots.px4.failsafe).
            self.manual.start(rate_hz=MANUAL_CONTROL_HZ)
        if self.manual.running:
            self.manual.sticks.set(throttle=self.profile.arming_throttle(self.telemetry.mode_name))
            self.manual.send_once()
            # The override reaches the vehicle's RC input on its next read, an arm command
            # at once: sent straight after, the arming check can see the old throttle
            # (ArduCopter: "Throttle (RC3) is not neutral").
            with contextlib.suppress(TimeoutError):
                await self.telemetry.sleep(ARM_STICK_SETTLE_S, timeout=2.0)
        if not force:
            await self.wait_ready(ready_timeout, progress)
        deadline = time.monotonic() + ready_timeout
        while True:
            try:
                await self.action.arm(force=force)
                return
            except RefusedError as exc:
                passing = any(f in str(exc) for f in self.profile.transient_arm_refusals)
                if not passing or time.monotonic() > deadline:
                    raise
                if progress is not None:
                    progress(ReadyState(False, (str(exc),)))
            self.send_heartbeat()
            with contextlib.suppress(TimeoutError):
                await self.telemetry.sleep(TRANSIENT_REFUSAL_RETRY_S, timeout=5.0)

    async def reboot(self, timeout: float = REBOOT_TIMEOUT_S) -> None:
        """Reboot the disarmed autopilot (MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN) and wait until
        it reports from a new start, its telemetry asked for again (a restarted vehicle has
        forgotten every rate it was asked for).

        The new start shows in its clock: ``time_boot_ms`` back below the value before. An
        autopilot that streams nothing until asked (ArduCopter) is asked for SYSTEM_TIME
        until then.

        Raises
        ------
        RefusedError
            When it is armed, or refuses the reboot.
        NoVehicleError
            When it does not report from a new start within ``timeout`` wall seconds.
        """
        t = self.telemetry
        if t.armed:
            raise RefusedError("reboot: the vehicle is armed (it reboots on the ground only)")
        before = t.time_boot_ms
        # A clock that fell shows a new start only if a report comes before the new clock
        # has passed the old one: a SITL far faster than real time on a loaded machine can
        # be past it by its first report. An autopilot that counts its boots says it then.
        counter = self.profile.boot_count_param
        boots = await self._boot_count(counter)
        await self.action.command_checked(M.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN, [1.0], "reboot")
        deadline = time.monotonic() + timeout

        def restarted(tm: Telemetry) -> bool:
            return 0 < tm.time_boot_ms < before

        while not restarted(t):
            if time.monotonic() > deadline:
                raise NoVehicleError(f"reboot: the vehicle did not come back within {timeout:g} s")
            if boots is not None and (now := await self._boot_count(counter)) is not None:
                if now > boots:
                    break
            with contextlib.suppress(HexaError):
                await self.action.command_long(
                    M.MAV_CMD_SET_MESSAGE_INTERVAL,
                    (M.MAVLINK_MSG_ID_SYSTEM_TIME, 5e5),
                    timeout=0.5,
                    retries=1,
                )
            with contextlib.suppress(TimeoutError):
                await t.wait_for(restarted, 1.0)
        # what the vehicle said of its pre-arm checks before it rebooted no longer holds
        # (ArduCopter refused to arm with "Gyros inconsistent" right after its new start)
        t.sys_status = None
        await self.profile.request_streams(self)

    async def _boot_count(self, name: str) -> float | None:
        """The vehicle's boot counter ``name`` read now; None without one or an answer."""
        if not name:
            return None
        try:
            return await self.param.get(name, timeout=0.5, retries=1)
        except HexaError:
            return None

    def send_heartbeat(self) -> None:
        """Send one ground-station HEARTBEAT now, besides the one a second of :func:`connect`.

        A campaign against a SITL far faster than real time adds its own in vehicle time, so
        that the vehicle's ground-station failsafe hears from it as often as in real time.
        """
        self.conn.send(_gcs_heartbeat())

    def _start_heartbeat(self) -> None:
        self._heartbeat_task = asyncio.get_running_loop().create_task(_heartbeats(self.conn))

    async def close(self) -> None:
        """Stop the RC streamer (releasing the channels), the heartbeat, the link and
        the local vehicle if one was started."""
        if self._closed:
            return
        self._closed = True
        with contextlib.suppress(Exception):
            await self.manual.stop()
        if self._heartbeat_task is not None:
            self._heartbeat_task.cancel()
            with contextlib.suppress(BaseException):
                await self._heartbeat_task
        self.telemetry.close()
        self.ftp.close()
        self.conn.close()
        if self.sitl is not None:
            await asyncio.to_thread(self.sitl.stop)

    async def __aenter__(self) -> Vehicle:
        return self

    async def __aexit__(self, *exc: object) -> None:
        await self.close()


#: Sent as ``custom_mode`` of this process's ground-station heartbeats (otherwise unused in
#: a GCS's heartbeat): two links of one hexagcs (the terminal UI and the campaign it runs)
#: are one ground station, another hexagcs on the same vehicle is not
#: (:mod:`hexagcs.campaigns.hold`).
PROCESS_MARK = secrets.randbits(31) | 1


def _gcs_heartbeat() -> Any:
    return M.MAVLink_heartbeat_message(
        M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, PROCESS_MARK, M.MAV_STATE_ACTIVE, 3
    )


async def _heartbeats(conn: MavConnection, period: float = HEARTBEAT_PERIOD_S) -> None:
    while True:
        conn.send(_gcs_heartbeat())
        await asyncio.sleep(period)


def _is_vehicle_heartbeat(m: Any) -> bool:
    return m.type != M.MAV_TYPE_GCS and m.autopilot != M.MAV_AUTOPILOT_INVALID


async def connect(
    address: str | None = None,
    timeout: float = 10.0,
    tlog_path: str | os.PathLike | None = None,
    *,
    speedup: float | str = 1.0,
    state_dir: str | os.PathLike | None = None,
    source_system: int = GCS_SYSID,
    source_component: int = GCS_COMPID,
    signing_key: bytes | None = None,
    identify_autopilot: bool = True,
) -> Vehicle:
    """Connect to a vehicle, wait for its HEARTBEAT and identify its autopilot.

    Parameters
    ----------
    address : str, optional
        ``udpin:HOST:PORT``, ``udpout:HOST:PORT`` or ``tcp:HOST:PORT``. Without one a
        local ``hexa-sitl`` is started (``speedup``, ``state_dir``) and stopped again by
        :meth:`Vehicle.close`.
    timeout : float
        Seconds to wait for the vehicle's heartbeat (not counting the local vehicle's
        start-up).
    tlog_path : str or os.PathLike, optional
        Write every packet of the session to this ``.tlog``.
    speedup, state_dir
        Options of the local vehicle (only without ``address``).
    source_system, source_component : int
        Our MAVLink ids.
    signing_key : bytes, optional
        Sign everything sent with this 32-byte MAVLink 2 key; default the one the
        command line set (``--signing-key-file``, :func:`hexagcs.link.signing.use_by_default`).
    identify_autopilot : bool
        Ask the vehicle which autopilot it runs (AUTOPILOT_VERSION, marker parameters),
        set ``vehicle.profile`` and request the telemetry that profile needs.

    Raises
    ------
    NoVehicleError
        When no vehicle heartbeat arrives within ``timeout``, or the socket cannot be
        opened.
    UsageError
        For a malformed address.
    """
    sitl = None
    if address is None:
        sitl = LocalSitl(speedup=speedup, state_dir=state_dir)
        sitl.start()
        try:
            address = await sitl.wait_ready()
        except BaseException:
            sitl.stop()
            raise
    try:
        addr = parse_address(address)
        tlog = TlogWriter(tlog_path) if tlog_path is not None else None
        key = signing_key if signing_key is not None else signing.default_key()
        conn = MavConnection(source_system, source_component, tlog, signing_key=key)
        try:
            conn.attach(await open_transport(addr, conn.feed, conn.feed_datagrams, timeout))
            beats = asyncio.get_running_loop().create_task(_heartbeats(conn, DISCOVERY_PERIOD_S))
            try:
                hb = await conn.wait_message(_is_vehicle_heartbeat, timeout, types=("HEARTBEAT",))
            finally:
                beats.cancel()
            if hb is None:
                hint = ""
                if addr.scheme == "udpout" and not addr.local_port:
                    hint = (
                        " (a vehicle that answers only the first ground station it heard, as"
                        " PX4 does, ignores a new port: use udpout:HOST:PORT:LOCALPORT with"
                        " the same LOCALPORT every time)"
                    )
                raise NoVehicleError(f"no vehicle heartbeat on {addr} within {timeout:g} s{hint}")
        except BaseException:
            conn.close()
            raise
        vehicle = Vehicle(conn, hb.get_srcSystem(), hb.get_srcComponent(), sitl)
        vehicle.telemetry._on_message(hb)
        vehicle._start_heartbeat()
        if identify_autopilot:
            try:
                await attach(vehicle, await identify(vehicle))
            except BaseException:
                await vehicle.close()
                raise
        return vehicle
    except BaseException:
        if sitl is not None:
            sitl.stop()
        raise


async def read_params(address: str, names: list[str]) -> dict[str, float]:
    """The vehicle's values of ``names``, read over a connection of their own (a tuner's
    record of the gains before and after another tuner ran)."""
    v = await connect(address, timeout=15.0)
    try:
        return {n: await v.param.get(n) for n in names}
    finally:
        await v.close()


def run_sync(
    func: Callable[[Vehicle], Awaitable[T]], address: str | None = None, **connect_kw: Any
) -> T:
    """Connect, ``await func(vehicle)``, close; for callers without an event loop.

    Ctrl-C and SIGTERM close the vehicle (releasing RC, stopping a local one) and then
    raise KeyboardInterrupt.
    """
    terminated = False

    async def main() -> T:
        nonlocal terminated
        loop = asyncio.get_running_loop()
        task = asyncio.current_task()

        def on_term() -> None:
            nonlocal terminated
            terminated = True
            if task is not None:
                task.cancel()

        # Event loops without signal support (Windows, or not the main thread) raise here;
        # SIGTERM then keeps its default action.
        with contextlib.suppress(NotImplementedError, RuntimeError, ValueError):
            loop.add_signal_handler(signal.SIGTERM, on_term)
        vehicle = await connect(address, **connect_kw)
        try:
            return await func(vehicle)
        finally:
            await vehicle.close()

    try:
        return asyncio.run(main())
    except asyncio.CancelledError:
        if terminated:
            raise KeyboardInterrupt from None
        raise
