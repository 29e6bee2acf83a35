"""A real ArduCopter SITL as a child process of the test run.

The binary comes from the environment variable ``HEXAGCS_ARDUCOPTER`` (the path of an
``arducopter`` SITL build); the defaults files ``copter.parm`` and ``copter-hexa.parm``
(ArduPilot's autotest defaults) are looked up beside it. Without the variable the tests
that need it skip and say why.

Each vehicle runs in its own scratch directory (``eeprom.bin``, ``logs/``, ``terrain/``),
wiped (``-w``) at start, on an instance ``-I N`` whose ports are free (TCP 5760+10N, the RC
input UDP 5501+10N) and held by a lock file for as long as it runs, so that several test
runs on one machine never share a vehicle. ``--serial0 udpclient:127.0.0.1:PORT`` sends its
MAVLink to ``PORT``, where the ground station under test listens (``udpin:``). ArduCopter
polls its parent and exits with it; :meth:`ArduCopterSitl.stop` ends it at teardown.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import random
import socket
import subprocess
import tempfile
from collections.abc import Iterator
from pathlib import Path

from conftest import claim_number, free_udp_port, require_executable, terminate

ENV_VAR = "HEXAGCS_ARDUCOPTER"
#: Lockstep speedup. 50 keeps ArduCopter's 400 Hz loop, EKF and MAVLink reliable on two
#: shared cores (measured: about 10x real time reached under a load average of 8, pre-arm
#: ready in about 2.5 s of wall time, all 1354 parameters in under 2 s).
DEFAULT_SPEEDUP = 50
#: Canberra (ArduPilot's autotest home): the SITL's GPS needs a location.
HOME = "-35.363261,149.165230,584,353"
#: Instances tried; 0 is left to anyone running a SITL by hand.
INSTANCES = range(1, 400)
#: For flights whose throttle the ground station flies (SYSTEMID entered from STABILIZE,
#: steps in ACRO): at 50 on a quiet machine (about 30x real time) the stick stream fell
#: behind, ArduCopter still saw the vehicle landed when the runner entered STABILIZE
#: ("throttle too high") or a sweep flew into the ground; 10 keeps the sticks in step.
MANUAL_THROTTLE_SPEEDUP = 10


def binary() -> Path | None:
    """The ``arducopter`` binary named by ``HEXAGCS_ARDUCOPTER``, or None when unset."""
    value = os.environ.get(ENV_VAR)
    return Path(value) if value else None


def require_binary() -> Path:
    """The binary, or skip the calling test saying why."""
    return require_executable(ENV_VAR, "an ArduCopter SITL binary")


def _bindable(kind: int, port: int, host: str = "0.0.0.0") -> bool:
    with socket.socket(socket.AF_INET, kind) as s:
        try:
            s.bind((host, port))
        except OSError:
            return False
    return True


def _ports_free(n: int) -> bool:
    return _bindable(socket.SOCK_STREAM, 5760 + 10 * n) and _bindable(
        socket.SOCK_DGRAM, 5501 + 10 * n
    )


def _claim_instance(rng: random.Random) -> tuple[int, int]:
    """An instance number whose ports are free, and the open lock file that holds it."""
    candidates = list(INSTANCES)
    rng.shuffle(candidates)
    return claim_number("hexagcs-arducopter-instances", candidates, _ports_free)


class ArduCopterSitl:
    """One running ArduCopter SITL.

    Attributes
    ----------
    address : str
        What the ground station connects to (``udpin:127.0.0.1:PORT``).
    port : int
        The UDP port its serial0 sends MAVLink to.
    instance : int
        Its ``-I`` number.
    workdir : Path
        Its scratch directory; DataFlash logs are in ``workdir / "logs"``.
    """

    def __init__(self, workdir: Path, speedup: float = DEFAULT_SPEEDUP, *extra: str) -> None:
        exe = require_binary()
        self.workdir = workdir
        self.workdir.mkdir(parents=True, exist_ok=True)
        self.speedup = speedup
        self.instance, self._lock_fd = _claim_instance(random.Random())
        self.port = free_udp_port()
        self.address = f"udpin:127.0.0.1:{self.port}"
        here = exe.parent
        defaults = ",".join(str(here / f) for f in ("copter.parm", "copter-hexa.parm"))
        self.cmd = [
            str(exe),
            "--model",
            "hexa",
            "--speedup",
            str(speedup),
            "--defaults",
            defaults,
            f"-I{self.instance}",
            "--home",
            HOME,
            "--sim-address",
            "127.0.0.1",
            "--serial0",
            f"udpclient:127.0.0.1:{self.port}",
            "--serial1",
            "none",
            "--serial2",
            "none",
            "-w",
            *extra,
        ]
        self.output_path = workdir / "arducopter.out"
        with open(self.output_path, "w") as fh:
            self.proc = subprocess.Popen(
                self.cmd, cwd=workdir, stdout=fh, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL
            )

    @property
    def logs_dir(self) -> Path:
        """Where the vehicle writes its DataFlash logs."""
        return self.workdir / "logs"

    def output(self) -> str:
        """What the process printed so far."""
        try:
            return self.output_path.read_text(errors="replace")
        except OSError:
            return ""

    def alive(self) -> bool:
        return self.proc.poll() is None

    def stop(self, timeout: float = 10.0) -> int | None:
        """SIGTERM (SIGKILL after ``timeout``), wait, release the instance."""
        terminate(self.proc, timeout)
        if self._lock_fd is not None:
            with contextlib.suppress(OSError):
                os.close(self._lock_fd)
            self._lock_fd = None
        return self.proc.returncode

    def __enter__(self) -> ArduCopterSitl:
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()


@contextlib.contextmanager
def one_vehicle_at_a_time() -> Iterator[None]:
    """Hold the machine's ArduCopter test lock: one ArduCopter SITL flies at a time.

    Its 400 Hz loop in lockstep, the ground station flying its sticks and the pytest worker
    beside them fill two cores; two such flights at once (two xdist workers) left one
    verification step unmeasured, its stick stream behind the vehicle. The other worker
    waits here and goes on with its own tests afterwards.
    """
    path = Path(tempfile.gettempdir()) / "hexagcs-arducopter-tests.lock"
    with open(path, "a+") as fh:
        fcntl.flock(fh.fileno(), fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fh.fileno(), fcntl.LOCK_UN)


def read_params(address: str, names) -> dict[str, float]:
    """The vehicle's values of ``names`` over a connection of its own."""
    import asyncio

    from hexagcs.vehicle import connect

    async def go():
        v = await connect(address, timeout=30)
        try:
            return {n: await v.param.get(n, timeout=3.0, retries=5) for n in names}
        finally:
            await v.close()

    return asyncio.run(go())
