"""A real PX4 SITL (its SIH quadrotor) as a child of the test run.

The launcher comes from the environment variable ``HEXAGCS_PX4`` (the path of
``run-px4 DIR [-i N]``, which starts ``px4`` with PX4's own SIH physics in DIR); without
it the tests that need it skip and say why.

Each vehicle gets a fresh state directory (fresh parameters) and an instance number
``-i N`` nobody else on the machine uses: PX4 keeps ``/tmp/px4_lock-N`` and its UDP ports
are 18570+N and the like, so two test processes (pytest-xdist's workers) must not share
one. The number starts from the worker's and is held by a lock file while it runs.
``DIR/px4-rc.params`` holds ``param set-default SDLOG_MODE 0``: it logs while armed only,
so its ULog files stay small. ``PX4_SIM_SPEED_FACTOR`` runs it faster than real time.

PX4 gets SIGTERM when the *thread* that started it exits (the launcher sets the parent-death
signal), so it is started from a thread of its own that lives until :meth:`Px4Sitl.stop`.

Its ground-station link answers only the first sender it hears for the rest of the run:
every connection of a test module uses the same local UDP port
(``udpout:127.0.0.1:18570+N:LOCALPORT``).
"""

from __future__ import annotations

import asyncio
import contextlib
import fcntl
import os
import subprocess
import threading
from pathlib import Path

from conftest import claim_number, free_udp_port, require_executable, terminate

ENV_VAR = "HEXAGCS_PX4"
#: Lockstep speed-up: EKF2's tilt alignment takes 32 s of vehicle time (about 4 s at 10x);
#: the launcher's README measured take-off, hover and landing working at 10x and 20x.
DEFAULT_SPEED = 10
#: Instances tried after the worker's own; 0 is left to anyone running PX4 by hand.
INSTANCES = range(1, 64)
GCS_PORT_BASE = 18570
RC_PARAMS = "param set-default SDLOG_MODE 0\n"
#: A vehicle set up for identification campaigns: PX4 reads SDLOG_PROFILE when its logger
#: starts, so the topics a campaign's datasets read at the loop rate (24: system
#: identification and high rate, without the default set) are chosen at boot.
CAMPAIGN_RC_PARAMS = RC_PARAMS + "param set-default SDLOG_PROFILE 24\n"
START_TIMEOUT_S = 60.0


def require_launcher() -> Path:
    """The launcher, or skip the calling test saying why."""
    return require_executable(ENV_VAR, "PX4's SITL launcher (run-px4)")


def _worker_number() -> int:
    worker = os.environ.get("PYTEST_XDIST_WORKER", "gw0")
    digits = "".join(c for c in worker if c.isdigit())
    return int(digits or 0)


def _claim_instance() -> tuple[int, int]:
    """An instance number no PX4 on the machine uses, and the open lock file holding it:
    the worker's own first (gw0 → 1, gw1 → 2), then the others."""
    first = 1 + _worker_number()
    candidates = [first, *(n for n in INSTANCES if n != first)]
    return claim_number("hexagcs-px4-instances", candidates, lambda n: not _px4_running(n))


def _px4_running(n: int) -> bool:
    """Whether a PX4 server of instance ``n`` holds its lock file (PX4 flocks it)."""
    path = Path("/tmp") / f"px4_lock-{n}"  # PX4's own place for it (px4_daemon)
    if not path.exists():
        return False
    try:
        fd = os.open(path, os.O_RDWR)
    except OSError:
        return True
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        return True
    finally:
        os.close(fd)
    return False


def _link_module_wrappers(exe_dir: Path, workdir: Path) -> None:
    """PX4's start-up script runs its modules as ``px4-<module>`` (symlinks to ``px4``).
    Where a copy of the build turned them into plain files, link them in DIR, which the
    launcher puts first on PATH when DIR/px4-rc.params exists."""
    for wrapper in exe_dir.glob("px4-*"):
        if wrapper.suffix == ".sh" or os.access(wrapper, os.X_OK):
            continue
        target = workdir / wrapper.name
        if not target.exists():
            target.symlink_to(exe_dir / "px4")


class Px4Sitl:
    """One running PX4 SITL.

    Attributes
    ----------
    address : str
        What hexagcs connects to (``udpout:127.0.0.1:PORT:LOCALPORT``).
    instance : int
        Its ``-i`` number.
    workdir : Path
        Its state directory; ULog files are under ``workdir / "log"``.
    speed : float
        Its ``PX4_SIM_SPEED_FACTOR``.
    rc_params : str
        PX4 shell commands run before its modules start (``DIR/px4-rc.params``).
    """

    def __init__(
        self, workdir: Path, speed: float = DEFAULT_SPEED, rc_params: str = RC_PARAMS
    ) -> None:
        exe = require_launcher()
        self.workdir = workdir
        self.workdir.mkdir(parents=True, exist_ok=True)
        (self.workdir / "px4-rc.params").write_text(rc_params)
        _link_module_wrappers(exe.parent / "bin", self.workdir)
        self.speed = speed
        self.instance, self._lock_fd = _claim_instance()
        self.local_port = free_udp_port()
        self.address = f"udpout:127.0.0.1:{GCS_PORT_BASE + self.instance}:{self.local_port}"
        self.cmd = [str(exe), str(self.workdir), "-i", str(self.instance)]
        self.output_path = workdir / "px4.out"
        self.proc: subprocess.Popen | None = None
        self._started = threading.Event()
        self._stop = threading.Event()
        self._error: BaseException | None = None
        self._thread = threading.Thread(target=self._run, name=f"px4-{self.instance}", daemon=True)
        self._thread.start()
        self._started.wait(30)
        if self._error is not None:
            raise self._error

    def _run(self) -> None:
        env = dict(os.environ, PX4_SIM_SPEED_FACTOR=str(self.speed))
        try:
            with open(self.output_path, "w") as fh:
                self.proc = subprocess.Popen(
                    self.cmd,
                    cwd=self.workdir,
                    stdout=fh,
                    stderr=subprocess.STDOUT,
                    stdin=subprocess.DEVNULL,
                    env=env,
                )
        except BaseException as exc:
            self._error = exc
            self._started.set()
            return
        self._started.set()
        self._stop.wait()
        terminate(self.proc, 10.0)

    def output(self) -> str:
        """What PX4 printed so far."""
        try:
            return self.output_path.read_text(errors="replace")
        except OSError:
            return ""

    def module(self, name: str, *args: str) -> subprocess.CompletedProcess:
        """Run PX4's ``px4-<name> --instance N ARGS`` against it (e.g. ``logger stop``)."""
        wrapper = self.workdir / f"px4-{name}"
        if not wrapper.exists():
            wrapper = require_launcher().parent / "bin" / f"px4-{name}"
        cmd = [str(wrapper), "--instance", str(self.instance), *args]
        return subprocess.run(cmd, cwd=self.workdir, capture_output=True, text=True, timeout=30)

    def alive(self) -> bool:
        return self.proc is not None and self.proc.poll() is None

    def ulogs(self) -> list[Path]:
        """Its ULog files, oldest first (PX4 names them by the time they were started)."""
        return sorted((self.workdir / "log").glob("*/*.ulg"))

    def wait_estimator(self, timeout: float = START_TIMEOUT_S) -> None:
        """Wait until hexagcs hears it and its estimator runs (ATTITUDE streams)."""
        from hexagcs.vehicle import connect

        async def go() -> None:
            v = await connect(self.address, timeout=timeout)
            try:
                await v.telemetry.wait_for(lambda t: "ATTITUDE" in t.seen, timeout)
            finally:
                await v.close()

        try:
            asyncio.run(go())
        except Exception as exc:
            raise RuntimeError(f"PX4 did not come up: {exc}\n{self.output()[-3000:]}") from exc

    def stop(self) -> int | None:
        """SIGTERM it (SIGKILL if it lingers), wait, release the instance."""
        self._stop.set()
        self._thread.join(30)
        if self._lock_fd is not None:
            with contextlib.suppress(OSError):
                os.close(self._lock_fd)
            self._lock_fd = None
        return self.proc.returncode if self.proc is not None else None

    def __enter__(self) -> Px4Sitl:
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()


@contextlib.contextmanager
def campaign_vehicle(tmp_path_factory, name: str, speed: float):
    """A PX4 booted for campaigns (:data:`CAMPAIGN_RC_PARAMS`) at ``speed``, its estimator
    running, in a fresh directory named after ``name``; stopped on leaving."""
    require_launcher()
    s = Px4Sitl(tmp_path_factory.mktemp(name), speed=speed, rc_params=CAMPAIGN_RC_PARAMS)
    try:
        s.wait_estimator()
        yield s
    finally:
        s.stop()


async def wait_vehicle_s(tm, predicate, vehicle_s: float, what: str) -> None:
    """Wait until ``predicate(tm)`` holds, for at most ``vehicle_s`` seconds of the
    vehicle's own time (a wall ceiling of 20 times that, plus 30 s, for a vehicle that
    stopped talking).

    Raises
    ------
    AssertionError
        Saying ``what`` did not happen in time.
    """
    end_ms = tm.clock.now_ms() + vehicle_s * 1000.0

    def done(t) -> bool:
        return predicate(t) or t.clock.now_ms() >= end_ms

    try:
        await tm.wait_for(done, 20.0 * vehicle_s / DEFAULT_SPEED + 30.0)
    except TimeoutError:
        pass
    said = "; ".join(m.text for m in list(tm.messages)[-8:])
    assert predicate(tm), (
        f"{what} within {vehicle_s:g} s of vehicle time: {tm.mode_name}, "
        f"{'armed' if tm.armed else 'disarmed'}, altitude {tm.altitude:.2f} m; it said: {said}"
    )
