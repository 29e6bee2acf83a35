"""A verification that fails on a real PX4 SITL (``HEXAGCS_PX4``) puts the gains before the
upload back: ``hexagcs verify --gains FILE`` uploads a deliberately weak yaw rate loop,
flies its verification in ACRO, fails it, and exits 10 with the vehicle's own gains read
back from it and the vehicle landed and disarmed.
"""

from __future__ import annotations

import asyncio
import json
import subprocess
import sys

import pytest

from hexagcs import qgcparams
from hexagcs.errors import EXIT_NOT_VERIFIED
from hexagcs.tune.autotune import STEP_REFLIGHTS
from hexagcs.vehicle import connect

#: PX4_SIM_SPEED_FACTOR, as the campaign tests: a loaded ground station's pauses cost the
#: sticks half the vehicle time they cost at 10x.
SPEED = 5
#: MAV_LANDED_STATE_ON_GROUND (EXTENDED_SYS_STATE.landed_state).
ON_GROUND = 1
#: A fifth of PX4's default yaw P and no integral: the SIH quad's yaw rate settles at a
#: fraction of its set-point (the rotors' drag torque against a small gain), so a 20°/s
#: step never crosses 90 % of it by what is flown, not by the luck of a log hole. Yaw,
#: so that the weak loop leaves the vehicle level to land and to arm again.
WEAK_YAW = {"MC_YAWRATE_K": 1.0, "MC_YAWRATE_P": 0.04, "MC_YAWRATE_I": 0.0}


@pytest.fixture(scope="module")
def px4_sitl(tmp_path_factory: pytest.TempPathFactory):
    from px4 import campaign_vehicle

    with campaign_vehicle(tmp_path_factory, "px4v", SPEED) as s:
        yield s


async def _state(address: str, names: list[str]) -> tuple[dict[str, float], bool, int | None]:
    """The parameters ``names`` as the vehicle has them, whether it is armed, and its
    landed state (None: no EXTENDED_SYS_STATE within 10 s of wall time)."""
    v = await connect(address, timeout=30)
    landed: list[int] = []

    def on(msg) -> None:
        if msg.get_type() == "EXTENDED_SYS_STATE":
            landed.append(int(msg.landed_state))

    sub = v.conn.subscribe(on)
    try:
        values = {n: await v.param.get(n) for n in names}
        await v.telemetry.wait_for(lambda _: bool(landed), 10.0)
        return values, v.telemetry.armed, landed[-1] if landed else None
    finally:
        sub.cancel()
        await v.close()


def test_a_failed_verification_exits_10_with_the_previous_gains_back_and_the_vehicle_landed(
    px4_sitl, tmp_path
):
    addr = px4_sitl.address
    names = sorted(WEAK_YAW)
    before, armed, _ = asyncio.run(_state(addr, names))
    assert not armed and before != WEAK_YAW
    gains = tmp_path / "weak_yaw.params"
    qgcparams.save(gains, WEAK_YAW, sysid=1, header={"Stack": "PX4"})
    out = tmp_path / "v"
    r = subprocess.run(
        [sys.executable, "-m", "hexagcs.cli", "--connect", addr,
         "verify", "--axes", "yaw", "--gains", str(gains), "--out", str(out)],
        capture_output=True, text=True, timeout=600, cwd=tmp_path,
    )  # fmt: skip
    assert r.returncode == EXIT_NOT_VERIFIED, (r.returncode, r.stderr[-2000:])
    err = r.stderr.strip()
    assert "\n" not in err, err
    assert "yaw: the rate step measured no rise" in err, err
    assert f"in {STEP_REFLIGHTS + 1} flight(s)" in err, err
    assert "the previous gains are back on the vehicle" in err, err
    # The weak gains flew (the verification's own record of the vehicle) ...
    flown = json.loads((out / "verify" / "manifest.json").read_text())["parameters"]
    assert {n: flown[n] for n in names} == pytest.approx(WEAK_YAW)
    # ... and the vehicle has its own again, read back from it, on the ground, disarmed.
    after, armed, landed = asyncio.run(_state(addr, names))
    assert after == before
    assert not armed and landed == ON_GROUND, (armed, landed)
    assert json.loads((out / "upload.json").read_text())["state"] == "restored"
    assert qgcparams.load_values(out / "previous.param") == pytest.approx(before)
