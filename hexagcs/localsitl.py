"""A local ``hexa-sitl`` started and stopped by the ground station.

Without an address hexagcs runs its own simulated vehicle: :class:`LocalSitl` starts
``python -m sitl`` listening on a free UDP port of 127.0.0.1 (port 0, the vehicle prints
the port it got), with a temporary state directory unless one is given, and stops it
with SIGINT (the vehicle closes its log) when done, on interpreter exit and after
Ctrl-C. The child runs in its own session so that Ctrl-C reaches only the ground
station, which then stops the vehicle in order; on Linux the kernel also sends it
SIGTERM should the ground station die without cleaning up (``PR_SET_PDEATHSIG``).
"""

from __future__ import annotations

import asyncio
import atexit
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from collections import deque
from pathlib import Path

from hexagcs.errors import NoVehicleError

_READY = re.compile(r"listening on udp ([0-9.]+):(\d+)")
#: CPU seconds the vehicle may use before it listens (the first start compiles the flight
#: kernel, about 10 CPU-s); where its CPU time cannot be read, wall seconds.
STARTUP_TIMEOUT_S = 60.0
#: ... and at most this many times that in wall time, for a vehicle the machine starves.
STARTUP_CEILING_FACTOR = 5.0


def cpu_seconds(pid: int) -> float | None:
    """CPU time (user and system, s) process ``pid`` has had; None where unknown."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
    except (OSError, IndexError, ValueError):
        return None


class StartupWatch:
    """Whether a starting process has had its time: ``timeout`` of its own CPU time.

    A loaded machine gives a starting vehicle a fraction of a core, so its start is
    measured by the CPU it got (as a command's confirmation is by the vehicle's clock),
    within a wall-clock ceiling of ``STARTUP_CEILING_FACTOR`` times ``timeout``.
    """

    def __init__(self, pid: int, timeout: float = STARTUP_TIMEOUT_S) -> None:
        self.pid = pid
        self.timeout = timeout
        self.wall0 = time.monotonic()
        self.cpu0 = cpu_seconds(pid) or 0.0

    def expired(self) -> bool:
        """True once the process has used ``timeout`` CPU-s, or the wall ceiling passed."""
        wall = time.monotonic() - self.wall0
        cpu = cpu_seconds(self.pid)
        if cpu is None:
            return wall >= self.timeout
        return cpu - self.cpu0 >= self.timeout or wall >= STARTUP_CEILING_FACTOR * self.timeout

    def said(self) -> str:
        """How long it had, for an error message."""
        wall = time.monotonic() - self.wall0
        cpu = cpu_seconds(self.pid)
        if cpu is None:
            return f"{wall:.0f} s"
        return f"{wall:.0f} s ({cpu - self.cpu0:.0f} s of CPU)"


def _die_with_parent() -> None:
    # Runs in the child between fork and exec: ask the kernel for SIGTERM when the
    # parent exits, so a killed ground station leaves no vehicle behind.
    try:
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, int(signal.SIGTERM))  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass


class LocalSitl:
    """One ``hexa-sitl`` child process.

    Parameters
    ----------
    speedup : float or "max"
        ``--speedup`` of the vehicle (1 = real time).
    state_dir : str or os.PathLike, optional
        ``--state-dir``; a temporary directory, removed on stop, when omitted.
    seed : int
        ``--seed``.
    extra_args : sequence of str
        Further ``hexa-sitl`` options.
    """

    def __init__(
        self,
        speedup: float | str = 1.0,
        state_dir: str | os.PathLike | None = None,
        seed: int = 0,
        extra_args: tuple[str, ...] | list[str] = (),
    ) -> None:
        self.speedup = speedup
        self._tmp: str | None = None
        if state_dir is None:
            self._tmp = tempfile.mkdtemp(prefix="hexa-sitl-")
            state_dir = self._tmp
        self.state_dir = Path(state_dir)
        self.seed = seed
        self.extra_args = list(extra_args)
        self.proc: subprocess.Popen | None = None
        self.port: int | None = None
        self.output: deque[str] = deque(maxlen=200)
        self._ready = threading.Event()

    @property
    def address(self) -> str:
        """``udpout:127.0.0.1:PORT`` once started."""
        if self.port is None:
            raise NoVehicleError("local hexa-sitl not started")
        return f"udpout:127.0.0.1:{self.port}"

    @property
    def logs_dir(self) -> Path:
        return self.state_dir / "logs"

    def command(self) -> list[str]:
        """The command line run."""
        speed = self.speedup if isinstance(self.speedup, str) else f"{float(self.speedup):g}"
        return [
            sys.executable,
            "-m",
            "sitl",
            "--listen",
            "127.0.0.1:0",
            "--speedup",
            str(speed),
            "--state-dir",
            str(self.state_dir),
            "--seed",
            str(self.seed),
            *self.extra_args,
        ]

    def start(self) -> None:
        """Start the process (returns at once; see :meth:`wait_ready`)."""
        self.state_dir.mkdir(parents=True, exist_ok=True)
        try:
            self.proc = subprocess.Popen(
                self.command(),
                stdin=subprocess.DEVNULL,
                stdout=subprocess.DEVNULL,
                stderr=subprocess.PIPE,
                text=True,
                start_new_session=True,
                preexec_fn=_die_with_parent if sys.platform.startswith("linux") else None,
            )
        except OSError as exc:
            raise NoVehicleError(f"cannot start hexa-sitl: {exc}") from exc
        threading.Thread(target=self._read_output, daemon=True).start()
        atexit.register(self.stop)

    def _read_output(self) -> None:
        assert self.proc is not None and self.proc.stderr is not None
        for line in self.proc.stderr:
            line = line.rstrip()
            self.output.append(line)
            m = _READY.search(line)
            if m and self.port is None:
                self.port = int(m.group(2))
                self._ready.set()
        self._ready.set()  # exited: wake the waiter

    def _check(self) -> bool:
        if self.port is not None:
            return True
        if self._ready.is_set() or (self.proc is not None and self.proc.poll() is not None):
            tail = "; ".join(list(self.output)[-3:]) or "no output"
            raise NoVehicleError(f"hexa-sitl exited before listening: {tail}")
        return False

    def _watch(self, timeout: float) -> StartupWatch:
        if self.proc is None:
            raise NoVehicleError("local hexa-sitl not started")
        return StartupWatch(self.proc.pid, timeout)

    def _not_started(self, watch: StartupWatch) -> NoVehicleError:
        said = watch.said()
        self.stop()
        return NoVehicleError(f"hexa-sitl did not start within {said}")

    async def wait_ready(self, timeout: float = STARTUP_TIMEOUT_S) -> str:
        """Wait (without blocking the loop) until the vehicle listens; its address.

        ``timeout`` is CPU seconds of the vehicle's own (see :class:`StartupWatch`).
        """
        watch = self._watch(timeout)
        while not self._check():
            if watch.expired():
                raise self._not_started(watch)
            await asyncio.sleep(0.02)
        return self.address

    def wait_ready_sync(self, timeout: float = STARTUP_TIMEOUT_S) -> str:
        """:meth:`wait_ready` for code without an event loop."""
        watch = self._watch(timeout)
        while not self._ready.wait(0.1):
            if watch.expired():
                break
        if not self._check():
            raise self._not_started(watch)
        return self.address

    def stop(self, timeout: float = 10.0) -> int | None:
        """Stop the vehicle (SIGINT, then SIGKILL after ``timeout``); its exit code."""
        code = None
        proc = self.proc
        if proc is not None:
            if proc.poll() is None:
                try:
                    proc.send_signal(signal.SIGINT)
                    code = proc.wait(timeout)
                except subprocess.TimeoutExpired:
                    proc.kill()
                    code = proc.wait()
                except ProcessLookupError:
                    pass
            code = proc.returncode if code is None else code
        if self._tmp is not None:
            shutil.rmtree(self._tmp, ignore_errors=True)
            self._tmp = None
        try:
            atexit.unregister(self.stop)
        except Exception:
            pass
        return code

    def __enter__(self) -> LocalSitl:
        self.start()
        self.wait_ready_sync()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()
