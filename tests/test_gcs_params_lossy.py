"""Parameter writes through a link that drops 40 % of the frames each way.

A real ``hexa-sitl`` behind the real lossy relay (``hexagcs.link.relay``), written to by
real ``hexagcs params`` processes. Every value is in range, so nothing may be reported
as refused: a set whose echo was lost is read back, and one that nothing confirms is
"no answer" (exit 3, as for ``params set``), never a refusal (exit 4).
"""

from __future__ import annotations

import asyncio
import json
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest
from relay import lossy_relay

from hexagcs.errors import EXIT_NO_VEHICLE, EXIT_OK
from hexagcs.localsitl import LocalSitl
from hexagcs.params import same_value
from hexagcs.vehicle import connect

# In-range values different from the defaults (the excitation's settings: harmless).
VALUES: dict[str, float] = {
    "SID_MAGNITUDE": 12.0,
    "SID_F_START_HZ": 0.2,
    "SID_F_STOP_HZ": 4.0,
    "SID_T_REC": 120.0,
    "SID_T_FADE_IN": 1.5,
    "SID_T_FADE_OUT": 2.5,
    "SID_NOISE_HZ": 2.0,
    "SID_NOISE": 0.2,
    "SID_POS_SCALE": 0.4,
    "SID_DBL_T": 0.5,
    "SID_ANG_ERR": 15.0,
    "ATC_RAT_RLL_IMAX": 25.0,
    "ATC_RAT_PIT_IMAX": 25.0,
    "ATC_RAT_YAW_IMAX": 25.0,
}


@pytest.fixture()
def sitl(tmp_path: Path) -> Iterator[LocalSitl]:
    with LocalSitl(speedup=20, state_dir=tmp_path / "vehicle") as s:
        yield s


@pytest.fixture()
def lossy(sitl: LocalSitl) -> Iterator[str]:
    with lossy_relay(sitl.port, 0.4, 5) as address:
        yield address


def _params(address: str, tmp: Path, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "hexagcs.cli", "--connect", address, "params", *args]
        + ["--no-tlog", "--timeout", "20"],
        capture_output=True,
        text=True,
        cwd=tmp,
        timeout=180,
    )


def _vehicle_values(address: str) -> dict[str, float]:
    async def go():
        v = await connect(address, timeout=15.0)
        try:
            return {n: await v.param.get(n) for n in VALUES}
        finally:
            await v.close()

    return asyncio.run(go())


def test_lost_echoes_are_not_refusals(sitl: LocalSitl, lossy: str, tmp_path: Path) -> None:
    gains = tmp_path / "sid.param"
    gains.write_text("".join(f"{n} {v:g}\n" for n, v in VALUES.items()))
    r = _params(lossy, tmp_path, "upload", str(gains), "--json")
    assert r.returncode in (EXIT_OK, EXIT_NO_VEHICLE), (r.returncode, r.stdout, r.stderr)
    report = json.loads(r.stdout)
    statuses = {p["name"]: p["status"] for p in report["params"]}
    assert "refused" not in statuses.values(), report
    assert (r.returncode == EXIT_NO_VEHICLE) == ("unanswered" in statuses.values())
    # One parameter alone: the same codes, applied or no answer, never a refusal.
    r = _params(lossy, tmp_path, "set", "SID_MAGNITUDE", "13")
    assert r.returncode in (EXIT_OK, EXIT_NO_VEHICLE), (r.returncode, r.stderr)
    if r.returncode == EXIT_NO_VEHICLE:
        assert "no answer" in r.stderr and len(r.stderr.strip().splitlines()) == 1
    else:
        statuses["SID_MAGNITUDE"], VALUES["SID_MAGNITUDE"] = "set", 13.0
    # What was reported set is set (read over the clean link).
    held = _vehicle_values(sitl.address)
    for name, status in statuses.items():
        if status == "set":
            assert same_value(held[name], VALUES[name]), (name, held[name])
