"""Gains designed for ArduCopter's AC_PID, uploaded to the real ArduCopter SITL
(``HEXAGCS_ARDUCOPTER``) with every parameter verified."""

from __future__ import annotations

import asyncio
import json

from hexagcs import paramfile
from hexagcs.cli import main
from hexagcs.vehicle import connect

# A hexarotor roll model, normalised rate-controller output → rad/s.
MODEL = {"axis": "roll", "continuous": {"num": [12640.0], "den": [1.0, 34.32, 170.4],
                                        "delay": 0.00375}}  # fmt: skip


def test_tuned_gains_upload_and_read_back(arducopter_module, tmp_path, capsys):
    model = tmp_path / "roll.json"
    model.write_text(json.dumps(MODEL))
    gains = tmp_path / "roll.param"
    rc = main(["tune", str(model), "--pole=-15+10j", "--autopilot", "arducopter",
               "--gains", str(gains)])  # fmt: skip
    assert rc == 0, capsys.readouterr().err
    values = paramfile.load(gains)
    # AC_PID's eight, the target's acceleration limit and the angle loop's P
    assert len(values) == 10 and values["ATC_RAT_RLL_P"] != 0.135
    assert 3.0 <= values["ATC_ANG_RLL_P"] <= 12.0
    assert values["ATC_ACCEL_R_MAX"] != 110000.0
    capsys.readouterr()
    rc = main(["--connect", arducopter_module.address, "--json", "params", "upload", str(gains)])
    out = capsys.readouterr().out
    assert rc == 0, out
    report = json.loads(out)
    assert report["ok"] and report["refused"] == 0
    statuses = {e["name"]: e["status"] for e in report["params"]}
    assert set(statuses) == set(values)
    assert statuses["ATC_RAT_RLL_P"] == "set" and "refused" not in statuses.values()

    async def read_back():
        v = await connect(arducopter_module.address, timeout=30)
        try:
            return {n: await v.param.get(n) for n in values}
        finally:
            await v.close()

    flown = asyncio.run(read_back())
    assert paramfile.diff(values, flown, tol=1e-6) == []  # float32 on the vehicle
