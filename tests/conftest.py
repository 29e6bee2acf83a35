"""Shared fixtures: a real ``hexa-sitl`` process on UDP loopback and a pymavlink client.

``start_sitl(*args, speedup=30)`` starts the process on a free port with ``--state-dir``
in the test's temporary directory, waits (with a time-out) until it answers a heartbeat
and stops it with SIGTERM at teardown. :class:`Client` waits on simulation time where it
can (``time_boot_ms`` of the telemetry) and re-sends its RC override and heartbeat while
it waits, like a ground station does.
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

os.environ["MAVLINK20"] = "1"

from pymavlink import mavutil  # noqa: E402

from hexagcs.localsitl import StartupWatch  # noqa: E402
from sitl.link.mav import mavlink  # noqa: E402

M = mavlink
START_TIMEOUT_S = 30.0


def free_udp_port() -> int:
    """A UDP port on 127.0.0.1 nobody is bound to now."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def run_own_time(cmd: list[str], cpu_timeout: float, **kw: Any) -> subprocess.CompletedProcess:
    """``subprocess.run(cmd, capture_output=True, text=True)`` whose time-out is
    ``cpu_timeout`` seconds of the child's own CPU time (:class:`StartupWatch`): on a
    loaded machine a command's imports take many times their CPU time in wall time."""
    with subprocess.Popen(
        cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **kw
    ) as proc:
        watch = StartupWatch(proc.pid, cpu_timeout)
        while True:
            try:
                out, err = proc.communicate(timeout=0.2)
                break
            except subprocess.TimeoutExpired:
                if watch.expired():
                    proc.kill()
                    proc.communicate()
                    raise AssertionError(f"{cmd} still running after {watch.said()}") from None
    return subprocess.CompletedProcess(cmd, proc.returncode, out, err)


def require_executable(env_var: str, what: str) -> Path:
    """The executable named by the environment variable ``env_var``; skips the calling
    test, saying it needs ``what``, when the variable is unset, and fails it when the
    path is no executable file."""
    value = os.environ.get(env_var)
    if not value:
        pytest.skip(f"{env_var} is not set: these tests need the path of {what}")
    path = Path(value)
    if not path.is_file() or not os.access(path, os.X_OK):
        pytest.fail(f"{env_var}={path} is not an executable file")
    return path


def claim_number(
    lock_name: str, candidates: list[int], usable: Callable[[int], bool]
) -> tuple[int, int]:
    """The first of ``candidates`` whose lock file (``TMPDIR/lock_name/N.lock``) no other
    process holds and for which ``usable(n)`` is true, and the open lock file holding it
    (close it to release the number)."""
    import fcntl
    import tempfile

    lock_dir = Path(tempfile.gettempdir()) / lock_name
    lock_dir.mkdir(exist_ok=True)
    for n in candidates:
        fd = os.open(lock_dir / f"{n}.lock", os.O_CREAT | os.O_RDWR, 0o666)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(fd)
            continue
        if usable(n):
            return n, fd
        os.close(fd)
    raise RuntimeError(f"no free number in {lock_name}")


def terminate(proc: subprocess.Popen, timeout: float = 15.0) -> int:
    """SIGTERM, SIGKILL after ``timeout`` s; the exit code."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(timeout)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(5)
    return proc.returncode


class Client:
    """A pymavlink ground station talking to one SITL.

    Parameters
    ----------
    port : int
        The SITL's UDP port.
    source_system, source_component : int
        This client's MAVLink address.
    """

    def __init__(self, port: int, source_system: int = 255, source_component: int = 190) -> None:
        self.conn = mavutil.mavlink_connection(
            f"udpout:127.0.0.1:{port}",
            source_system=source_system,
            source_component=source_component,
        )
        self.mav = self.conn.mav
        self.boot_ms = 0  # latest time_boot_ms seen
        self.rc: list[int] | None = None
        self._rc_sent_ms = -(10**9)
        self._hb_sent = 0.0
        self.texts: list[str] = []
        self.heartbeat_enabled = True
        self.heartbeat_period = 0.5  # wall seconds

    def close(self) -> None:
        self.conn.close()

    def heartbeat(self) -> None:
        self.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        self._hb_sent = time.monotonic()

    def send_rc(self, *chans: int) -> None:
        """Override channels 1.. (kept and re-sent every 0.2 s of simulation time)."""
        self.rc = list(chans) + [65535] * (18 - len(chans))
        self.mav.rc_channels_override_send(1, 1, *self.rc)
        self._rc_sent_ms = self.boot_ms

    def _pump(self) -> None:
        now = time.monotonic()
        if self.heartbeat_enabled and now - self._hb_sent > self.heartbeat_period:
            self.heartbeat()
        if self.rc is not None and self.boot_ms - self._rc_sent_ms >= 200:
            self.mav.rc_channels_override_send(1, 1, *self.rc)
            self._rc_sent_ms = self.boot_ms

    def recv(self, timeout: float = 0.1) -> Any:
        """One message (or None), keeping ``boot_ms`` and ``texts`` up to date."""
        self._pump()
        m = self.conn.recv_match(blocking=True, timeout=timeout)
        if m is None:
            return None
        if m.get_type() == "BAD_DATA":
            return None
        t = getattr(m, "time_boot_ms", None)
        if t is not None and m.get_srcSystem() == 1:
            self.boot_ms = max(self.boot_ms, t)
        if m.get_type() == "STATUSTEXT":
            if m.id and m.chunk_seq:
                # Continuation of a long text: extend the text it belongs to.
                self.texts[-1] += m.text
            else:
                self.texts.append(m.text)
        return m

    def wait(
        self,
        types: str | list[str],
        cond: Callable[[Any], bool] | None = None,
        timeout: float = 10.0,
    ) -> Any:
        """The first message of ``types`` satisfying ``cond`` within ``timeout`` wall s."""
        types = [types] if isinstance(types, str) else types
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            m = self.recv(min(0.1, max(end - time.monotonic(), 0.001)))
            if m is not None and m.get_type() in types and (cond is None or cond(m)):
                return m
        return None

    def wait_sim(self, seconds: float, timeout: float = 30.0) -> bool:
        """Let ``seconds`` of simulation time pass (pumping RC and heartbeats)."""
        start = self.boot_ms
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            self.recv(0.05)
            if self.boot_ms - start >= seconds * 1000:
                return True
        return False

    def wait_text(self, fragment: str, timeout: float = 10.0) -> str | None:
        """A STATUSTEXT containing ``fragment`` (also one already received)."""
        end = time.monotonic() + timeout
        while True:
            for t in self.texts:
                if fragment in t:
                    return t
            if time.monotonic() >= end:
                return None
            self.recv(0.05)

    def connect(self, timeout: float = START_TIMEOUT_S) -> Any:
        """Heartbeat until the vehicle answers; returns its HEARTBEAT."""
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            self.heartbeat()
            m = self.wait("HEARTBEAT", lambda m: m.get_srcSystem() == 1, 0.3)
            if m is not None:
                return m
        return None

    # -- protocol helpers ------------------------------------------------------------

    def command(self, cmd: int, *params: float, timeout: float = 5.0) -> Any:
        """COMMAND_LONG and its COMMAND_ACK."""
        p = list(params) + [0.0] * (7 - len(params))
        self.mav.command_long_send(1, 1, cmd, 0, *p)
        return self.wait("COMMAND_ACK", lambda m: m.command == cmd, timeout)

    def param_get(self, name: str, timeout: float = 5.0) -> Any:
        # Re-requested every second, as a ground station does: a datagram lost on a busy
        # machine (or in a flood) must not read as "no answer".
        end = time.monotonic() + timeout
        while True:
            self.mav.param_request_read_send(1, 1, name.encode(), -1)
            left = end - time.monotonic()
            msg = self.wait("PARAM_VALUE", lambda m: m.param_id == name, min(1.0, max(left, 0)))
            if msg is not None or time.monotonic() >= end:
                return msg

    def param_set(self, name: str, value: float, ptype: int | None = None, timeout=5.0) -> Any:
        if ptype is None:
            ptype = M.MAV_PARAM_TYPE_REAL32
        self.mav.param_set_send(1, 1, name.encode(), value, ptype)
        return self.wait("PARAM_VALUE", lambda m: m.param_id == name, timeout)

    def set_mode(self, mode: int) -> Any:
        return self.command(M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, mode)

    def arm(self, force: bool = False) -> Any:
        return self.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1, 21196 if force else 0)

    def disarm(self, force: bool = False) -> Any:
        return self.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 21196 if force else 0)

    def takeoff(self, climb_s: float = 2.0) -> None:
        """ALT_HOLD, arm, climb for ``climb_s`` of simulation time, then hold."""
        ack = self.set_mode(2)
        assert ack is not None and ack.result == M.MAV_RESULT_ACCEPTED, ack
        self.send_rc(1500, 1500, 1500, 1500)
        self.wait_sim(0.3)
        ack = self.arm()
        assert ack is not None and ack.result == M.MAV_RESULT_ACCEPTED, (ack, self.texts[-3:])
        self.send_rc(1500, 1500, 1900, 1500)
        assert self.wait_sim(climb_s)
        self.send_rc(1500, 1500, 1500, 1500)

    def state(self, timeout: float = 5.0) -> tuple[Any, Any]:
        """The next HEARTBEAT and VFR_HUD of the vehicle."""
        hb = self.wait("HEARTBEAT", lambda m: m.get_srcSystem() == 1, timeout)
        hud = self.wait("VFR_HUD", None, timeout)
        return hb, hud


class Sitl:
    """A running ``hexa-sitl`` process."""

    def __init__(self, proc: subprocess.Popen, port: int, state_dir: Path, log: Path) -> None:
        self.proc = proc
        self.port = port
        self.state_dir = state_dir
        self.log_path = log
        self.clients: list[Client] = []
        self.listening = False

    def wait_listening(self) -> None:
        """Until the process says it listens: its start (a first one compiles the flight
        kernel) is given CPU time of its own, which a loaded machine hands out slowly."""
        watch = StartupWatch(self.proc.pid)
        while not self.listening:
            self.listening = "listening on udp" in self.stderr()
            if not self.listening:
                code = self.proc.poll()
                assert code is None, f"hexa-sitl exited ({code}):\n{self.stderr()}"
                assert not watch.expired(), f"hexa-sitl not listening after {watch.said()}"
                time.sleep(0.05)

    def client(self, connect: bool = True, **kw: Any) -> Client:
        c = Client(self.port, **kw)
        self.clients.append(c)
        if connect:
            self.wait_listening()
            hb = c.connect()
            assert hb is not None, f"no heartbeat from hexa-sitl; stderr:\n{self.stderr()}"
        return c

    def stderr(self) -> str:
        try:
            return self.log_path.read_text()
        except OSError:
            return ""

    def stop(self, timeout: float = 15.0) -> int:
        """SIGTERM and wait; returns the exit code."""
        for c in self.clients:
            c.close()
        self.clients.clear()
        return terminate(self.proc, timeout)


@pytest.fixture(autouse=True)
def _ground_station_state(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Each test's ground stations (and the processes it starts) keep their records of
    unfinished gain uploads in the test's own directory, never in the user's."""
    monkeypatch.setenv("HEXAGCS_STATE_DIR", str(tmp_path / "gcs-state"))


@pytest.fixture
def start_sitl(tmp_path: Path) -> Iterator[Callable[..., Sitl]]:
    """Factory: ``start_sitl(*extra_args, speedup=30, state_dir=None, port=0)`` →
    :class:`Sitl` (``port`` 0: a free one; another: a vehicle restarted where it was)."""
    started: list[Sitl] = []

    def start(
        *args: str, speedup: str | float = 30, state_dir: Path | None = None, port: int = 0
    ) -> Sitl:
        port = port or free_udp_port()
        state = state_dir if state_dir is not None else tmp_path / "state"
        state.mkdir(parents=True, exist_ok=True)
        log = tmp_path / f"sitl-{len(started)}.stderr"
        cmd = [
            sys.executable,
            "-m",
            "sitl",
            "--listen",
            f"127.0.0.1:{port}",
            "--state-dir",
            str(state),
            "--speedup",
            str(speedup),
            "--verbose",
            *args,
        ]
        with open(log, "w") as fh:
            proc = subprocess.Popen(cmd, stdout=fh, stderr=subprocess.STDOUT)
        s = Sitl(proc, port, state, log)
        started.append(s)
        return s

    yield start
    for s in started:
        s.stop()


@pytest.fixture
def sitl(start_sitl: Callable[..., Sitl]) -> Sitl:
    """One running SITL at speedup 30."""
    return start_sitl()


# -- ArduCopter SITL (tests/arducopter.py) ------------------------------------------------


@pytest.fixture
def start_arducopter(tmp_path: Path) -> Iterator[Callable[..., Any]]:
    """Factory: ``start_arducopter(*extra_args, speedup=50)`` → ``ArduCopterSitl``.

    Skips (saying why) when ``HEXAGCS_ARDUCOPTER`` is unset; stops every vehicle started.
    """
    from arducopter import DEFAULT_SPEEDUP, ArduCopterSitl, one_vehicle_at_a_time, require_binary

    require_binary()
    started: list[ArduCopterSitl] = []

    def start(*args: str, speedup: float = DEFAULT_SPEEDUP) -> ArduCopterSitl:
        s = ArduCopterSitl(tmp_path / f"arducopter-{len(started)}", speedup, *args)
        started.append(s)
        return s

    with one_vehicle_at_a_time():
        yield start
        for s in started:
            s.stop()


@pytest.fixture(scope="module")
def arducopter_module(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Any]:
    """One ArduCopter SITL shared by the tests of a module (they run in order, one at a
    time, under ``--dist loadfile``); skips when ``HEXAGCS_ARDUCOPTER`` is unset."""
    from arducopter import ArduCopterSitl, one_vehicle_at_a_time, require_binary

    require_binary()
    with one_vehicle_at_a_time():
        s = ArduCopterSitl(tmp_path_factory.mktemp("arducopter"))
        yield s
        s.stop()


# -- PX4 SITL (tests/px4.py) ---------------------------------------------------------------


@pytest.fixture(scope="module")
def px4_module(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Any]:
    """One PX4 SITL (fresh state directory, its own instance) shared by the tests of a
    module, its estimator running; skips when ``HEXAGCS_PX4`` is unset."""
    from px4 import Px4Sitl, require_launcher

    require_launcher()
    s = Px4Sitl(tmp_path_factory.mktemp("px4"))
    try:
        s.wait_estimator()
        yield s
    finally:
        s.stop()
