"""RC override: stick model, vehicle-time streaming, and the vehicle obeying it."""

from __future__ import annotations

import asyncio
import json
import math
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from hexagcs.localsitl import LocalSitl
from hexagcs.rc import Sticks
from hexagcs.vehicle import connect


@pytest.fixture(scope="module")
def sitl(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LocalSitl]:
    with LocalSitl(speedup=5, state_dir=tmp_path_factory.mktemp("vehicle")) as s:
        yield s


def test_stick_model() -> None:
    s = Sticks(spring_s=0.05)
    s.set(roll=2.0, pitch=-0.5, throttle=0.7)
    assert s.pwm() == (2000, 1250, 1700, 1500)
    ch = s.channels()
    assert ch[:4] == [2000, 1250, 1700, 1500] and set(ch[4:]) == {65535}
    time.sleep(0.06)  # the spring is wall time: let it act
    assert s.pwm() == (1500, 1500, 1700, 1500)  # sticks centred, throttle held


def test_override_flies_the_vehicle(sitl: LocalSitl) -> None:
    async def go() -> None:
        v = await connect(sitl.address, timeout=5)
        tm, man = v.telemetry, v.manual
        try:
            await v.action.set_mode("ALT_HOLD")
            man.sticks.set(throttle=0.5)
            man.start(vehicle_time=True)  # 50 Hz of vehicle time at speedup 5
            await tm.wait_for(lambda t: t.rc_channels[2] == 1500, 5)
            await v.action.arm()

            # Throttle up in ALT_HOLD: climb.
            man.sticks.set(throttle=0.9)
            sent0, t0 = man.sent, tm.vehicle_time_s()
            await tm.wait_for(lambda t: t.altitude > 3.0 and t.climb > 0.3, 20)
            rate = (man.sent - sent0) / (tm.vehicle_time_s() - t0)
            # Per vehicle second (5 per wall second): wall-time pacing would give 10. A
            # loaded machine may miss some sends; the vehicle never sees more than 60.
            assert 25 < rate < 60
            man.sticks.set(throttle=0.5)  # hold the altitude
            await tm.sleep(2.0)

            # Roll stick right: a positive roll angle of about half ANGLE_MAX.
            man.sticks.set(roll=0.5)
            await tm.wait_for(lambda t: math.degrees(t.attitude.roll) > 8.0, 10)
            assert math.degrees(tm.attitude_target.roll) == pytest.approx(12.5, abs=1.0)
            man.sticks.centre()
            await tm.wait_for(lambda t: abs(math.degrees(t.attitude.roll)) < 3.0, 10)

            await man.stop()  # releases channels 1–4
            await tm.wait_for(lambda t: t.rc_channels[:4] == [0, 0, 0, 0], 5)
            await v.action.set_mode("LAND")
            await tm.wait_for(lambda t: not t.armed, 60)
        finally:
            await v.close()

    asyncio.run(go())


def test_scripted_inputs_by_callback(sitl: LocalSitl) -> None:
    async def go() -> None:
        v = await connect(sitl.address, timeout=5)
        times: list[float] = []

        def script(sticks: Sticks, t: float) -> None:
            times.append(t)
            sticks.set(yaw=0.3 if t < 1.0 else -0.3)

        try:
            v.manual.start(rate_hz=25, vehicle_time=True, on_send=script)
            await v.telemetry.wait_for(lambda t: t.rc_channels[3] == 1650, 5)
            await v.telemetry.wait_for(lambda t: t.rc_channels[3] == 1350, 10)
            await v.telemetry.wait_for(lambda t: bool(times) and times[-1] >= 3.0, 10)
            await v.manual.stop()
            steps = sorted(b - a for a, b in zip(times, times[1:], strict=False))
            # 25 Hz of vehicle time: 0.04 s apart (wall pacing would give 0.2 at
            # speedup 5). The median, because a ground process starved of CPU for a
            # moment resumes at the vehicle's time without bursting the missed sends
            # (one such stall in CI made a single 1.8 s step).
            assert 0.035 < steps[len(steps) // 2] < 0.1
            assert len(steps) > 30
        finally:
            await v.close()

    asyncio.run(go())


def test_cli_rc_holds_sticks(sitl: LocalSitl, tmp_path: Path) -> None:
    r = subprocess.run(
        [sys.executable, "-m", "hexagcs.cli", "--connect", sitl.address, "rc"]
        + ["--yaw", "0.2", "--throttle", "0", "--duration", "1", "--json"],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        timeout=60,
    )
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert out["sent"] >= 25 and out["end"]["time_boot_ms"] - out["start"]["time_boot_ms"] >= 1000
