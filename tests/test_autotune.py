"""The whole loop on the smoke mission against a real hexa-sitl: the tuned gains land on
the vehicle and the verification flight measures the step they give."""

import asyncio
import json
import subprocess
import sys
import time
from pathlib import Path

import pytest
from conftest import run_own_time

from hexagcs import paramfile
from hexagcs.campaigns.mission import load_mission
from hexagcs.localsitl import LocalSitl
from hexagcs.tune.angle_stage import OVERSHOOT_AGREE_PCT, OVERSHOOT_GOAL_PCT
from hexagcs.tune.autotune import autotune
from hexagcs.vehicle import connect
from sitl.core import SimCore
from sitl.params import defaults

SMOKE = Path(__file__).parent.parent / "missions" / "smoke.toml"


async def _with_sitl(tmp_path, body):
    """``await body(address)`` against a fresh local hexa-sitl, stopped afterwards."""
    sitl = LocalSitl(speedup="max", state_dir=tmp_path / "vehicle", seed=3)
    sitl.start()
    address = await sitl.wait_ready()
    try:
        return await body(address)
    finally:
        await asyncio.to_thread(sitl.stop)


async def _params(address, names=None):
    v = await connect(address, timeout=15.0)
    try:
        if names is None:
            return await v.param.fetch_all()
        return {n: await v.param.get(n) for n in names}
    finally:
        await v.close()


def test_autotune_smoke_end_to_end(tmp_path):
    async def main(address):
        summary = await autotune(load_mission(SMOKE), tmp_path / "out", address=address)
        return summary, await _params(address)

    summary, onboard = asyncio.run(_with_sitl(tmp_path, main))
    roll = summary["axes"]["roll"]
    assert roll["kp"] > 0 and roll["params"]
    gains = paramfile.load(tmp_path / "out" / "gains.param")
    for name, value in gains.items():
        assert onboard[name] == pytest.approx(value, rel=1e-5, abs=1e-6), name
    assert roll["designed"]["overshoot_pct"] >= 0
    assert roll["verified"]["rise_s"] > 0 and roll["verified"]["overshoot_pct"] >= 0
    # The flight bears the design out: overshoot within the designed one plus 10 points.
    assert roll["verified"]["overshoot_pct"] <= roll["designed"]["overshoot_pct"] + 10.0, roll
    summary_file = json.loads(
        (tmp_path / "out" / "autotune.json").read_text(), parse_constant=pytest.fail
    )
    assert summary_file["axes"]["roll"]["kp"] == pytest.approx(roll["kp"])
    # The doublet flown with the new gains is the one the designed closed loop predicts.
    assert roll["verified"]["doublet_design_fit_pct"] > 50.0, roll["verified"]
    assert roll["margins"]["flown_pm_deg"] > 30.0
    report = (tmp_path / "out" / "report.md").read_text()
    assert "| roll |" in report and "verified" in report
    # a log that kept the campaign's records: nothing flown again, nothing to warn of
    campaign = json.loads((tmp_path / "out" / "campaign" / "manifest.json").read_text())
    assert len(campaign["flights"]) == 1 and summary["campaign_warnings"] == []
    # The angle loop's P, designed by the rule on the closed rate loop just designed,
    # uploaded with the rate gains (read back above) and flown as an angle step in
    # STABILIZE, judged against its prediction in the verdict.
    angle = summary["angle"]["roll"]
    assert angle["param"] == "ATC_ANG_RLL_P"
    assert gains["ATC_ANG_RLL_P"] == pytest.approx(angle["p"], rel=1e-6)
    assert angle["designed"]["overshoot_pct"] <= 4.0 + 1e-6 and angle["pm_deg"] >= 30.0
    assert angle["verified"]["rise_s"] > 0 and angle["verified"]["verdict"], angle
    assert "| roll | ATC_ANG_RLL_P |" in report
    # The step flies as predicted: STABILIZE's throttle is the hover's, read over a steady
    # stretch of the altitude hold (one read at the turning points of the hold's bounce
    # after take-off flew the step at Uw 81 % against a 9 % hover, climbing at 3 m/s, and
    # overshot 10-13 % against 4 % predicted).
    flight = json.loads((tmp_path / "out" / "verify-angle" / "manifest.json").read_text())
    trim = SimCore(defaults()).trim.u_w / 100.0
    assert flight["flights"][0]["hover_throttle"] == pytest.approx([trim], abs=0.03), flight
    flown, predicted = angle["verified"]["overshoot_pct"], angle["predicted"]["overshoot_pct"]
    assert flown <= OVERSHOOT_GOAL_PCT, angle
    if angle["model_agreement"].get("extrapolated"):
        # The robust gate's slow fallback put the angle loop's band under the chirp's
        # 0.3 Hz: the prediction rests on an extrapolated model, and the result says so.
        assert any("lowest excitation (0.3 Hz)" in w for w in angle["warnings"]), angle
        assert angle["verified"]["verdict"] in (
            "flew as designed",
            "not as predicted on the extrapolated model",
        ), angle
    else:
        assert abs(flown - predicted) <= OVERSHOOT_AGREE_PCT, angle
        assert angle["verified"]["verdict"] == "flew as designed", angle


def test_autotune_cli_refuses_existing_result(tmp_path):
    out = tmp_path / "o"
    out.mkdir()
    (out / "autotune.json").write_text(json.dumps({}))
    cp = run_own_time(
        [sys.executable, "-m", "hexagcs.cli", "autotune", str(SMOKE), "--out", str(out)], 60
    )
    assert cp.returncode == 2 and "already holds" in cp.stderr


def test_gains_upload_remembers_and_restores_the_previous_values(tmp_path):
    from hexagcs.tune.autotune import _restore, _upload

    new = {"ATC_RAT_RLL_P": 31.0, "ATC_RAT_RLL_D": 4.5}

    async def main(address):
        report, before = await _upload(address, new, tmp_path / "out")
        flown = await _params(address, new)
        restored = await _restore(address, before)
        return report, before, flown, restored, await _params(address, new)

    report, before, flown, restored, after = asyncio.run(_with_sitl(tmp_path, main))
    assert report["ok"] and before == {"ATC_RAT_RLL_P": 10.0, "ATC_RAT_RLL_D": 20.0}
    assert flown == pytest.approx({"ATC_RAT_RLL_P": 31.0, "ATC_RAT_RLL_D": 4.5})
    assert restored and after == before


def _onboard(state_dir: Path) -> dict:
    """The parameters the vehicle has stored (it writes params.json atomically on every set)."""
    try:
        return json.loads((state_dir / "params.json").read_text())
    except (OSError, ValueError):
        return {}  # not written yet


def _cli(cwd, address, *args, timeout=120):
    """``hexagcs --connect ADDRESS ARGS…`` as a process in ``cwd`` (where its .tlog goes)."""
    return subprocess.run(
        [sys.executable, "-m", "hexagcs.cli", "--connect", address, *args],
        capture_output=True, text=True, timeout=timeout, cwd=cwd,
    )  # fmt: skip


# One PARAM_SET in flight at a time (the upload's window is 8, more than the six gains: over
# the lossy relay all six landed together in about one run in eight, before the kill could
# come between them); the interruption then always falls between two gains.
UPLOAD = (
    "import asyncio, json, sys; from pathlib import Path; "
    "import hexagcs.params; hexagcs.params.SET_WINDOW = 1; "
    "from hexagcs.tune.autotune import _upload; "
    "asyncio.run(_upload(sys.argv[1], json.loads(sys.argv[2]), Path(sys.argv[3])))"
)


def test_upload_killed_half_way_keeps_the_previous_gains_and_says_how_to_restore(tmp_path):
    """kill -9 of a ground station in the middle of autotune's gain upload (slowed by a
    relay losing 30 % of the frames each way): the previous gains were on disk
    before the first PARAM_SET; autotune and verify then refuse in one line (exit 7) that
    says how to restore, ``params`` commands warn, and the restore it names clears it."""
    from relay import lossy_relay

    sitl = LocalSitl(speedup=10, state_dir=tmp_path / "vehicle", seed=3)
    sitl.start()
    try:
        direct = asyncio.run(sitl.wait_ready())
        _killed_upload_then_restore(tmp_path, sitl, direct, lossy_relay)
    finally:
        sitl.stop()


def _killed_upload_then_restore(tmp_path, sitl, direct, lossy_relay):
    port = int(direct.rsplit(":", 1)[1])
    state = tmp_path / "vehicle"
    new = {f"ATC_RAT_{a}_{k}": v for a in ("RLL", "PIT", "YAW")
           for k, v in (("P", 13.0), ("D", 7.5))}  # fmt: skip
    out = tmp_path / "tuned"
    deadline = time.monotonic() + 120.0
    with lossy_relay(port, 0.3, seed=5) as slow:
        proc = subprocess.Popen([sys.executable, "-c", UPLOAD, slow, json.dumps(new), str(out)])
        try:
            # Killed as soon as the first gain has landed on the vehicle.
            while time.monotonic() < deadline and proc.poll() is None:
                if any(_onboard(state).get(n) == v for n, v in new.items()):
                    break
                time.sleep(0.001)
            assert proc.poll() is None, "the upload ended before it could be interrupted"
            assert (out / "previous.param").is_file()  # before the first PARAM_SET
            proc.kill()
            proc.wait(10)
        finally:
            if proc.poll() is None:
                proc.kill()
    landed = [n for n, v in new.items() if _onboard(state).get(n) == v]
    assert 0 < len(landed) < len(new), landed
    previous = paramfile.load(out / "previous.param")
    assert set(previous) == set(new) and all(previous[n] != new[n] for n in new)
    assert json.loads((out / "upload.json").read_text())["state"] == "in progress"
    restore = f"params load {out / 'previous.param'}"

    r = _cli(tmp_path, direct, "verify", "--out", str(tmp_path / "v"))
    assert r.returncode == 7 and r.stderr.count("\n") == 1 and restore in r.stderr, r.stderr
    assert not (tmp_path / "v").exists()
    r = _cli(tmp_path, direct, "autotune", str(SMOKE), "--out", str(tmp_path / "again"))
    assert r.returncode == 7 and restore in r.stderr, r.stderr
    assert not (tmp_path / "again" / "previous.param").exists()
    r = _cli(tmp_path, direct, "params", "get", "ATC_RAT_RLL_P")
    assert r.returncode == 0 and "warning" in r.stderr and restore in r.stderr, r.stderr

    # The restore the line names puts every previous gain back, and then nobody warns.
    r = _cli(tmp_path, direct, *restore.split())
    assert r.returncode == 0 and "warning" not in r.stderr, r.stderr
    assert asyncio.run(_params(direct, list(new))) == pytest.approx(previous)
    r = _cli(tmp_path, direct, "params", "get", "ATC_RAT_RLL_P")
    assert r.returncode == 0 and r.stderr == "", r.stderr
    assert json.loads((out / "upload.json").read_text())["state"] == "restored"


def test_a_verification_that_measured_no_rise_fails_and_restores(tmp_path):
    """Yaw gains with no integral and a fifth of the default P: the yaw rate creeps
    towards the 20°/s step and never crosses 90 % of it within the step, so every
    verification step measures no rise, not by the luck of a log hole but by what was
    flown (yaw, so that the weak loop leaves the vehicle level to land and arm again). The
    step is flown again, then the axis fails (it was exit 0 with a rise of null): the
    error says so and the gains before the upload are back on the vehicle."""
    from hexagcs.autopilots.hexa_sitl import HexaSitl
    from hexagcs.errors import HexaError
    from hexagcs.tune.autotune import STEP_REFLIGHTS, upload_and_verify

    new = {"ATC_RAT_YAW_P": 13.0, "ATC_RAT_YAW_I": 0.0, "ATC_RAT_YAW_D": 7.5}

    async def main(address):
        before = await _params(address, list(new))
        with pytest.raises(HexaError) as err:
            await upload_and_verify(address, new, tmp_path / "out", ["yaw"], {}, HexaSitl())
        return before, str(err.value), await _params(address, list(new))

    before, message, after = asyncio.run(_with_sitl(tmp_path, main))
    assert "yaw: the rate step measured no rise" in message, message
    assert f"in {STEP_REFLIGHTS + 1} flight(s)" in message and "not verified" in message
    assert "the previous gains are back on the vehicle" in message
    assert after == before and before != new
    assert (tmp_path / "out" / "verify" / f"step-again-{STEP_REFLIGHTS}").is_dir()


def _armed_now(watcher) -> bool | None:
    """Whether the vehicle reports itself armed (None: no heartbeat within 10 s)."""
    from conftest import M

    end = time.monotonic() + 10
    while time.monotonic() < end:
        if time.monotonic() - watcher.sent > 1.0:
            # Alive as a peer, but not as a ground station: the failsafe stays the vehicle's.
            watcher.mav.heartbeat_send(
                M.MAV_TYPE_ONBOARD_CONTROLLER, M.MAV_AUTOPILOT_INVALID, 0, 0, 0
            )
            watcher.sent = time.monotonic()
        m = watcher.recv_match(type="HEARTBEAT", blocking=True, timeout=0.2)
        if m is not None and m.get_srcSystem() == 1:
            return bool(m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)
    return None


@pytest.mark.timeout(900)  # two autotunes' worth of flights and identification
def test_autotune_resume_continues_a_killed_run(tmp_path):
    from pymavlink import mavutil

    from hexagcs.errors import EXIT_FILE

    # A longer gap than the shipped mission's, so the kill falls between the manoeuvres.
    mission = tmp_path / "smoke.toml"
    mission.write_text(SMOKE.read_text().replace("gap_s = 0.5", "gap_s = 10"))
    out = tmp_path / "out"
    manifest = out / "campaign" / "manifest.json"
    sitl = LocalSitl(speedup=20, state_dir=tmp_path / "vehicle", seed=3)
    sitl.start()
    try:
        address = asyncio.run(sitl.wait_ready())
        cmd = [sys.executable, "-m", "hexagcs.cli", "--connect", address, "--json", "autotune"]
        cmd += [str(mission), "--out", str(out), "--robust-samples", "0"]
        proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
        try:
            end = time.monotonic() + 120
            while time.monotonic() < end and proc.poll() is None:
                if manifest.exists() and "roll_chirp" in json.loads(manifest.read_text())["done"]:
                    break
                time.sleep(0.05)
            assert proc.poll() is None, proc.communicate()
            proc.kill()
        finally:
            proc.wait(10)
        # Let the vehicle's failsafe land it, heard by a peer that is no ground station.
        watcher = mavutil.mavlink_connection(address, source_system=254)
        watcher.sent = 0.0
        try:
            end = time.monotonic() + 120
            while _armed_now(watcher) is not False:
                assert time.monotonic() < end, "the vehicle did not land on its failsafe"
        finally:
            watcher.close()
        # Run again without --resume: refused in one line that names it.
        again = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
        assert again.returncode == EXIT_FILE, again.stderr
        assert "--resume" in again.stderr and len(again.stderr.strip().splitlines()) == 1
        # With it: the campaign goes on in a second flight, and the rest follows.
        done = subprocess.run([*cmd, "--resume"], capture_output=True, text=True, timeout=600)
        assert done.returncode == 0, done.stderr[-3000:]
    finally:
        sitl.stop()
    summary = json.loads(done.stdout)
    assert summary["axes"]["roll"]["kp"] > 0 and summary["axes"]["roll"]["verified"]
    man = json.loads(manifest.read_text())
    assert man["status"] == "complete" and man["done"] == ["roll_chirp", "roll_doublet"]
    assert len(man["flights"]) == 2 and man["restore"] == {}
    assert (out / "autotune.json").exists()
    # A result there already: nothing to resume.
    twice = subprocess.run([*cmd, "--resume"], capture_output=True, text=True, timeout=60)
    assert twice.returncode == 2 and "nothing to resume" in twice.stderr
