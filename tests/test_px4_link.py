"""hexagcs against a real PX4 SITL (``HEXAGCS_PX4``): recognition, telemetry, parameters
(bytewise INT32), modes, arming, a manual flight with MANUAL_CONTROL and the failsafe that
lands it when the ground station flying it is killed.

One vehicle serves the module; its tests run in order.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from px4 import wait_vehicle_s
from pymavlink.dialects.v20.common import MAV_LANDED_STATE_ON_GROUND as ON_GROUND

from hexagcs.autopilots import PX4
from hexagcs.cli import main
from hexagcs.vehicle import connect

HERE = Path(__file__).parent


def run(coro):
    return asyncio.run(coro)


def cli(px4, tmp_path, capsys, *argv: str) -> dict:
    code = main(["--connect", px4.address, *argv, "--json", "--tlog-dir", str(tmp_path)])
    out, err = capsys.readouterr()
    assert code == 0, out + err
    return json.loads(out)


def test_identified_as_px4_with_the_telemetry_it_was_asked_for(px4_module):
    async def go():
        v = await connect(px4_module.address, timeout=30)
        try:
            # SYSTEM_TIME and HIGHRES_IMU are not streamed unasked on its GCS link.
            await v.telemetry.wait_for(
                lambda t: (
                    {"ATTITUDE", "SYS_STATUS", "VFR_HUD", "SYSTEM_TIME", "HIGHRES_IMU"} <= t.seen
                ),
                60,
            )
            tm = v.telemetry
            return v.profile, tm.autopilot, tm.mav_type, v.target_system, tm.mode_name
        finally:
            await v.close()

    profile, autopilot, mav_type, sysid, mode = run(go())
    assert (autopilot, mav_type) == (12, 2), px4_module.output()[-2000:]
    assert isinstance(profile, PX4)
    assert profile.label.startswith("PX4 1.15"), profile.label
    assert sysid == px4_module.instance + 1
    assert mode == "AUTO.LOITER"  # PX4 boots in Hold


def test_status_command_names_the_autopilot(px4_module, tmp_path, capsys):
    status = cli(px4_module, tmp_path, capsys, "status")
    assert status["autopilot"] == "px4"
    assert status["mode"] == "AUTO.LOITER"
    assert abs(status["attitude_deg"]["roll"]) < 10


def test_every_parameter_fetched_and_an_int32_and_a_float_set_and_read_back(
    px4_module, tmp_path, capsys
):
    async def fetch():
        v = await connect(px4_module.address, timeout=30)
        try:
            return await v.param.fetch_all(timeout=60), v.param.count
        finally:
            await v.close()

    values, count = run(fetch())
    assert count is not None and count > 800
    assert len(values) == count
    # INT32s travel bytewise: read as such they are whole numbers.
    assert values["MAV_SYS_ID"] == px4_module.instance + 1
    assert values["SDLOG_MODE"] == 0  # from DIR/px4-rc.params
    assert values["COM_RC_IN_MODE"] == 1
    assert abs(values["MC_ROLLRATE_P"] - 0.15) < 1e-6

    got = cli(px4_module, tmp_path, capsys, "params", "set", "NAV_DLL_ACT", "3")
    assert (got["old"], got["value"]) == (0, 3)
    assert cli(px4_module, tmp_path, capsys, "params", "get", "NAV_DLL_ACT")["value"] == 3
    got = cli(px4_module, tmp_path, capsys, "params", "set", "MC_ROLLRATE_P", "0.16")
    assert abs(got["value"] - 0.16) < 1e-6
    reread = cli(px4_module, tmp_path, capsys, "params", "get", "MC_ROLLRATE_P")["value"]
    assert abs(reread - 0.16) < 1e-6
    # A fraction cannot be an integer parameter: refused (exit 4), the value unchanged.
    code = main(["--connect", px4_module.address, "params", "set", "NAV_DLL_ACT", "1.5"])
    assert code == 4
    capsys.readouterr()
    cli(px4_module, tmp_path, capsys, "params", "set", "NAV_DLL_ACT", "0")
    cli(px4_module, tmp_path, capsys, "params", "set", "MC_ROLLRATE_P", "0.15")
    assert cli(px4_module, tmp_path, capsys, "params", "get", "NAV_DLL_ACT")["value"] == 0


def test_mode_changes_confirmed_by_its_heartbeat(px4_module, tmp_path, capsys):
    for name in ("POSCTL", "ALTCTL", "STABILIZED", "AUTO.LOITER"):
        got = cli(px4_module, tmp_path, capsys, "mode", name)
        assert got["mode"] == name
        main_mode = (got["custom_mode"] >> 16) & 0xFF
        assert main_mode == {"POSCTL": 3, "ALTCTL": 2, "STABILIZED": 7, "AUTO.LOITER": 4}[name]


def test_arms_without_a_transmitter_and_disarms(px4_module, tmp_path, capsys):
    async def go():
        v = await connect(px4_module.address, timeout=30)
        try:
            await v.action.set_mode("POSCTL")
            await v.arm(ready_timeout=60)
            armed_at = time.time()
            armed = v.telemetry.armed
            sent = v.manual.sent
            await v.action.disarm()
            # PX4 names a ULog by the wall-clock second its logging began (HH_MM_SS.ulg):
            # a flight armed within the same second would replace this one's log, which
            # the download test below needs.
            await wait_wall_second_after(armed_at)
            return armed, sent, v.telemetry.armed
        finally:
            await v.close()

    armed, sent, still = run(go())
    # Arming streamed MANUAL_CONTROL, which PX4 takes as its RC receiver.
    assert armed and sent > 0 and not still


async def wait_wall_second_after(t: float, timeout: float = 5.0) -> None:
    """Return once the wall clock is in a later second than ``t`` (within ``timeout``)."""
    end = time.monotonic() + timeout
    while int(time.time()) <= int(t):
        assert time.monotonic() < end, "the wall clock did not move on"
        await asyncio.sleep(0.05)


def _restore(px4, values: dict) -> None:
    async def go():
        v = await connect(px4.address, timeout=30)
        try:
            report = await v.param.upload(values)
            assert report.ok, report.as_dict()
        finally:
            await v.close()

    if values:
        run(go())


def test_manual_flight_with_manual_control_takes_off_hovers_and_lands(px4_module):
    async def go():
        v = await connect(px4_module.address, timeout=30)
        tm = v.telemetry
        try:
            values = await v.param.fetch_all()
            await tm.wait_for(lambda t: t.clock.measured >= 0.5, 10)  # its speed
            wanted = v.profile.flight_params(values, tm.clock.speed)
            old = {n: values[n] for n in wanted}
            assert (await v.param.upload(wanted)).ok
            try:
                v.manual.sticks.set(throttle=0.5)
                v.manual.start(rate_hz=20)
                await v.action.set_mode("POSCTL")
                await v.arm(ready_timeout=60)
                v.manual.sticks.set(throttle=0.8)
                await wait_vehicle_s(tm, lambda t: t.altitude > 3.0, 30, "climbed past 3 m")
                v.manual.sticks.set(throttle=0.5)
                await wait_vehicle_s(
                    tm, lambda t: abs(t.climb) < 0.3, 15, "stopped climbing at mid stick"
                )
                hover = []
                end = tm.clock.now_ms() + 4000

                def sample(t) -> bool:
                    a = t.attitude
                    hover.append((t.altitude, math.degrees(a.roll), math.degrees(a.pitch)))
                    return t.clock.now_ms() >= end

                await tm.wait_for(sample, 60)
                v.manual.sticks.set(throttle=0.15)
                await wait_vehicle_s(tm, lambda t: not t.armed, 60, "landed and disarmed")
                # PX4 disarms on its land detector; the state it reports says so too
                await wait_vehicle_s(
                    tm, lambda t: t.landed_state == ON_GROUND, 10, "reported on the ground"
                )
                return hover, tm.altitude, tm.mode_name
            finally:
                await v.manual.stop()
                assert (await v.param.upload(old)).ok
        finally:
            await v.close()

    hover, alt_end, mode = run(go())
    alts = [h[0] for h in hover]
    assert min(alts) > 2.5, alts
    assert max(alts) - min(alts) < 2.0, alts  # POSCTL holds its height at mid stick
    assert max(abs(h[1]) for h in hover) < 10 and max(abs(h[2]) for h in hover) < 10
    # Down from the hover to the ground it took off from, as far as the estimate tells:
    # EKF2's height drifts by decimetres over a flight (0.52 m on one run), the land
    # detector above does not.
    assert alt_end < min(alts) - 2.0, (alt_end, min(alts))
    assert mode == "POSCTL"


def test_kill_9_of_the_ground_station_flying_it_lands_and_disarms(px4_module, tmp_path):
    saved = tmp_path / "saved.json"
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(HERE.parent), str(HERE)]))
    pilot = subprocess.Popen(
        [sys.executable, str(HERE / "px4_pilot.py"), px4_module.address, str(saved)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
    )
    try:
        line = pilot.stdout.readline()
        if not line.startswith("hovering"):
            # what PX4 said and whether it still runs, beside why the pilot gave up
            state = "running" if px4_module.alive() else "not running"
            raise AssertionError(
                f"{line}{pilot.stderr.read()}\nPX4 ({state}) last printed:\n"
                + px4_module.output()[-3000:]
            )
    finally:
        pilot.send_signal(signal.SIGKILL)
        pilot.wait(10)

    async def watch():
        # Same local port: PX4 answers only the ground station it first heard. This one
        # sends heartbeats but no sticks.
        v = await connect(px4_module.address, timeout=30)
        tm = v.telemetry
        modes = []

        def note(t) -> bool:
            if not modes or modes[-1] != t.mode_name:
                modes.append(t.mode_name)
            return not t.armed

        try:
            await wait_vehicle_s(tm, note, 90, "landed and disarmed by its failsafe")
            return modes, tm.altitude
        finally:
            await v.close()

    try:
        modes, alt = run(watch())
    finally:
        _restore(px4_module, json.loads(saved.read_text()) if saved.exists() else {})
    assert "AUTO.LAND" in modes, modes
    assert alt < 0.5


def test_ulog_download_resumes_and_is_byte_identical_to_the_file(px4_module, tmp_path, capsys):
    files = {f.stat().st_size: f for f in px4_module.ulogs()}
    assert len(files) >= 3, "the flights above left no ULogs"
    out = tmp_path / "short.ulg"

    async def interrupted():
        v = await connect(px4_module.address, timeout=30)
        try:
            entries = await v.logs.list()
            # The shortest: the arming test's, armed for a moment (the flights' take a
            # minute each to download).
            short = min(entries, key=lambda e: e.size)
            half = asyncio.Event()

            def progress(p) -> None:
                # Stopped at the first report: the short log comes down in a few of them.
                if 0 < p.fraction < 1:
                    half.set()

            task = asyncio.ensure_future(v.logs.download(short.id, out, progress=progress))
            waiter = asyncio.ensure_future(half.wait())
            await asyncio.wait({task, waiter}, timeout=120, return_when=asyncio.FIRST_COMPLETED)
            task.cancel()
            waiter.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await task
            return entries, short
        finally:
            await v.close()

    entries, short = run(interrupted())
    assert sorted(e.size for e in entries) == sorted(files)
    assert out.with_name(out.name + ".part").exists()
    got = cli(px4_module, tmp_path, capsys, "logs", "download", str(short.id), "--out", str(out))
    # PX4's default, LOG_REQUEST_DATA; finished over MAVFTP where PX4 stopped answering it
    # (seen on a loaded machine after the interrupted transfer).
    assert got["method"] in ("log", "log+ftp") and 0 < got["resumed"] < short.size
    data = out.read_bytes()
    assert data == files[short.size].read_bytes()
    assert data[:7] == b"ULog\x01\x12\x35"
    # Over MAVFTP too, from its dated directory.
    ftp = tmp_path / "ftp.ulg"
    args = ("logs", "download", str(short.id), "--out", str(ftp), "--method", "ftp")
    assert cli(px4_module, tmp_path, capsys, *args)["method"] == "ftp"
    assert ftp.read_bytes() == data
