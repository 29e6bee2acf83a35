"""Parameters through the API and every ``hexagcs params`` command, against hexa-sitl."""

from __future__ import annotations

import asyncio
import json
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

from hexagcs import paramfile
from hexagcs.errors import RefusedError
from hexagcs.link.mav import M, text_field
from hexagcs.localsitl import LocalSitl
from hexagcs.params import parse_pck, same_value
from hexagcs.vehicle import connect


@pytest.fixture(scope="module")
def sitl(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LocalSitl]:
    with LocalSitl(speedup=20, state_dir=tmp_path_factory.mktemp("vehicle")) as s:
        yield s


def cli(sitl: LocalSitl, cwd: Path, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "hexagcs.cli", "--connect", sitl.address, "params", *args],
        capture_output=True,
        text=True,
        cwd=cwd,
        timeout=60,
    )


def test_same_value_is_float32_tolerant() -> None:
    import numpy as np

    assert same_value(float(np.float32(0.1)), 0.1)
    assert same_value(float(np.float32(40000.123)), 40000.123)
    assert not same_value(1.0e-5, 1.1e-5)  # a tiny gain is not "unchanged"
    assert not same_value(0.135, 0.136)


def test_parse_pck_round_trip_from_the_vehicle_encoder() -> None:
    from sitl.link.params import pack_params
    from sitl.params import ParamStore

    store = ParamStore()
    for defaults in (False, True):
        store.set("ATC_RAT_RLL_P", 12.5, persist=False)
        got = parse_pck(pack_params(store, with_defaults=defaults))
        assert [p.name for p in got] == [p.name for p in store.decl]
        assert all(same_value(p.value, store[p.name]) for p in got)


def test_api_fetch_get_set_refuse_and_upload(sitl: LocalSitl) -> None:
    async def go() -> None:
        v = await connect(sitl.address, timeout=5)
        try:
            p = v.param
            by_ftp = await p.fetch_all()
            by_list = await p.fetch_all(use_ftp=False)
            assert by_ftp.keys() == by_list.keys() and len(by_ftp) > 100
            assert all(same_value(by_ftp[k], by_list[k]) for k in by_ftp)
            assert p.cache["DISARM_DELAY"].is_integer

            assert await p.set("ATC_RAT_RLL_P", 11.25) == 11.25
            assert await p.get("ATC_RAT_RLL_P") == 11.25
            assert await p.set("ATC_RAT_RLL_MU", 0.0015) == pytest.approx(0.0015, rel=1e-6)
            assert await p.set("DISARM_DELAY", 12) == 12
            with pytest.raises(RefusedError, match="outside"):  # the vehicle's reason
                await p.set("ATC_RAT_RLL_P", 5000)
            with pytest.raises(RefusedError, match="integer"):
                await p.set("DISARM_DELAY", 2.5)
            with pytest.raises(RefusedError, match="no such parameter"):
                await p.set("NO_SUCH_PARAM", 1)

            report = await p.upload(
                {"ATC_RAT_RLL_P": 11.25, "ATC_RAT_PIT_P": 10.5, "ATC_RAT_YAW_P": -3, "BOGUS": 1}
            )
            status = {e.name: e.status for e in report.entries}
            assert status == {
                "ATC_RAT_RLL_P": "unchanged",
                "ATC_RAT_PIT_P": "set",
                "ATC_RAT_YAW_P": "refused",
                "BOGUS": "refused",
            }
            assert not report.ok and "outside" in report.refused[0].reason
        finally:
            await v.close()

    asyncio.run(go())


def test_a_stale_answer_taken_for_the_echo_is_not_a_refusal(sitl: LocalSitl) -> None:
    # A PARAM_VALUE with the old value reaching the ground station just after each
    # PARAM_SET (a list stream or a late read answer still on its way) resolves the wait
    # for the echo. The vehicle applied the set, and says nothing against it: what it
    # reads now decides, not the stale answer.
    async def go() -> None:
        v = await connect(sitl.address, timeout=5)
        try:
            p = v.param
            await p.fetch_all()
            old = p.cache["SID_MAGNITUDE"]
            stale_mav = M.MAVLink(None, srcSystem=v.telemetry.target_system, srcComponent=1)
            send = v.conn.send
            stale_sent = 0

            def send_then_stale(msg) -> None:
                nonlocal stale_sent
                send(msg)
                if msg.get_type() == "PARAM_SET" and text_field(msg.param_id) == old.name:
                    stale = M.MAVLink_param_value_message(
                        old.name.encode(), old.value, old.type, p.count or 0, old.index
                    )
                    stale.pack(stale_mav)
                    p._on_value(stale)
                    stale_sent += 1

            v.conn.send = send_then_stale
            new = old.value + 1.0
            assert await p.set(old.name, new) == new
            assert stale_sent >= 1
            v.conn.send = send
            assert same_value(await p.get(old.name), new)
            await p.set(old.name, old.value)
        finally:
            await v.close()

    asyncio.run(go())


def test_cli_every_params_command(sitl: LocalSitl, tmp_path: Path) -> None:
    r = cli(sitl, tmp_path, "list", "ATC_RAT_*", "--json")
    assert r.returncode == 0, r.stderr
    listed = json.loads(r.stdout)
    assert "ATC_RAT_RLL_P" in listed and all(k.startswith("ATC_RAT_") for k in listed)

    r = cli(sitl, tmp_path, "set", "ATC_RAT_RLL_D", "21.5")
    assert r.returncode == 0 and "21.5" in r.stdout, r.stderr
    r = cli(sitl, tmp_path, "get", "ATC_RAT_RLL_D", "--json")
    assert json.loads(r.stdout) == {"name": "ATC_RAT_RLL_D", "value": 21.5}

    r = cli(sitl, tmp_path, "set", "ATC_RAT_RLL_D", "-4")
    assert r.returncode == 4 and "outside" in r.stderr and "Traceback" not in r.stderr
    r = cli(sitl, tmp_path, "get", "NO_SUCH_PARAM")
    assert r.returncode == 4 and "no such parameter" in r.stderr

    # save → a MAVProxy-format file with every parameter; load it back unchanged.
    saved = tmp_path / "all.param"
    assert cli(sitl, tmp_path, "save", str(saved)).returncode == 0
    lines = [ln for ln in saved.read_text().splitlines() if not ln.startswith("#")]
    assert lines == sorted(lines) and lines[0][16] == " "  # %-16.16s %f, sorted
    values = paramfile.load(saved)
    assert values["ATC_RAT_RLL_D"] == 21.5 and len(values) == len(listed) + len(
        [n for n in values if not n.startswith("ATC_RAT_")]
    )
    r = cli(sitl, tmp_path, "load", str(saved), "--json")
    report = json.loads(r.stdout)
    assert r.returncode == 0 and report["set"] == 0 and report["unchanged"] == len(values)

    # diff against an edited copy, then upload the gains file.
    gains = tmp_path / "gains.param"
    paramfile.save(gains, {"ATC_RAT_RLL_D": 19.0, "ATC_RAT_PIT_D": values["ATC_RAT_PIT_D"]})
    r = cli(sitl, tmp_path, "diff", str(gains), "--json")
    assert json.loads(r.stdout) == [{"name": "ATC_RAT_RLL_D", "file": 19.0, "vehicle": 21.5}]
    r = cli(sitl, tmp_path, "upload", str(gains))
    assert r.returncode == 0, r.stderr
    assert "ATC_RAT_RLL_D    set 19" in r.stdout and "ATC_RAT_PIT_D    unchanged" in r.stdout
    r = cli(sitl, tmp_path, "diff", str(gains))
    assert r.stdout.strip().endswith("0 differences")


def test_cli_upload_with_refused_values_exits_4(sitl: LocalSitl, tmp_path: Path) -> None:
    gains = tmp_path / "bad.param"
    gains.write_text("ATC_RAT_PIT_I 0.5\nATC_RAT_PIT_IMAX 250\nNOT_A_PARAM 1\n")
    r = cli(sitl, tmp_path, "upload", str(gains), "--json")
    assert r.returncode == 4
    out = {p["name"]: p for p in json.loads(r.stdout)["params"]}
    assert out["ATC_RAT_PIT_I"]["status"] == "set"
    assert out["ATC_RAT_PIT_IMAX"]["status"] == "refused"
    assert "outside" in out["ATC_RAT_PIT_IMAX"]["reason"]
    assert out["NOT_A_PARAM"]["status"] == "refused"
    r = cli(sitl, tmp_path, "upload", str(tmp_path / "missing.param"))
    assert r.returncode == 5 and "cannot read" in r.stderr


def test_cli_load_takes_hex_for_integer_parameters_only(sitl: LocalSitl, tmp_path: Path) -> None:
    f = tmp_path / "hex.param"
    f.write_text("LOG_FILE_MAX 0x0C\n")  # an INT32 parameter: as MAVProxy, hex is fine
    r = cli(sitl, tmp_path, "load", str(f))
    assert r.returncode == 0, r.stderr
    r = cli(sitl, tmp_path, "get", "LOG_FILE_MAX", "--json")
    assert json.loads(r.stdout)["value"] == 12
    for line, why in (("ATC_RAT_RLL_D 0x10", "hex values only"), ("ATC_RAT_RLL_D 1_9", "decimal")):
        f.write_text(line + "\n")
        r = cli(sitl, tmp_path, "load", str(f))
        assert r.returncode == 5 and f"{f}:1: bad value" in r.stderr and why in r.stderr
        assert len(r.stderr.strip().splitlines()) == 1
