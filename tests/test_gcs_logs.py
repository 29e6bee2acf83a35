"""Log download: byte-identical over LOG_DATA and FTP, under 10 % loss, resumed; erase."""

from __future__ import annotations

import asyncio
import json
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from relay import lossy_relay

from hexagcs.errors import RefusedError
from hexagcs.link.mav import M
from hexagcs.localsitl import LocalSitl
from hexagcs.vehicle import Vehicle, connect

SIZE = 3_000_000 + 47  # not a whole number of chunks


@pytest.fixture(scope="module")
def sitl(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LocalSitl]:
    state = tmp_path_factory.mktemp("vehicle")
    logs = state / "logs"
    logs.mkdir()
    (logs / "00000001.BIN").write_bytes(np.random.default_rng(7).bytes(SIZE))
    (logs / "LASTLOG.TXT").write_text("1\n")
    with LocalSitl(speedup=20, state_dir=state) as s:
        yield s


@pytest.fixture()
def lossy(sitl: LocalSitl) -> Iterator[str]:
    """The vehicle's address through a relay dropping 10 % of the frames each way."""
    with lossy_relay(sitl.port, 0.1, 11) as address:
        yield address


def run(address: str, func, timeout: float = 10.0):
    async def go():
        v = await connect(address, timeout=timeout)
        try:
            return await func(v)
        finally:
            await v.close()

    return asyncio.run(go())


@pytest.mark.parametrize("method", ["log", "ftp"])
def test_download_is_byte_identical(sitl: LocalSitl, tmp_path: Path, method: str) -> None:
    out = tmp_path / "log1.bin"
    seen = []

    async def go(v: Vehicle):
        entries = await v.logs.list()
        assert [(e.id, e.size) for e in entries] == [(1, SIZE)]
        return await v.logs.download(1, out, method=method, progress=seen.append)

    result = run(sitl.address, go)
    assert result.method == method and result.size == SIZE
    assert out.read_bytes() == (sitl.logs_dir / "00000001.BIN").read_bytes()
    assert not (tmp_path / "log1.bin.part").exists()
    assert seen[-1].done == SIZE and seen[-1].fraction == 1.0


@pytest.mark.parametrize("method", ["log", "ftp"])
def test_download_under_loss_both_ways(
    sitl: LocalSitl, lossy: str, tmp_path: Path, method: str
) -> None:
    out = tmp_path / "log1.bin"

    async def go(v: Vehicle):
        result = await v.logs.download(1, out, method=method)
        return result, v.telemetry.link

    result, link = run(lossy, go, timeout=10)
    assert out.read_bytes() == (sitl.logs_dir / "00000001.BIN").read_bytes()
    assert 5.0 < link.loss_percent < 15.0  # measured from the sequence numbers
    assert result.requests > 100  # gaps were asked for again


def test_auto_finishes_over_ftp_when_the_log_protocol_stalls(
    sitl: LocalSitl, tmp_path: Path
) -> None:
    """A vehicle whose profile prefers LOG_REQUEST_DATA (PX4) and stops answering it half
    way: the download goes on over MAVFTP from what had come, byte-identical."""
    out = tmp_path / "log1.bin"

    async def go(v: Vehicle):
        v.logs.auto_method = "log"
        deliver = v.logs._on_log_data
        got = [0]

        def vehicle_goes_quiet(sysid: int, compid: int, payload: bytes) -> None:
            got[0] += 1
            if got[0] <= 5000:  # about 450 kB, then nothing more comes
                deliver(sysid, compid, payload)

        v.conn.set_raw_handler(M.MAVLINK_MSG_ID_LOG_DATA, vehicle_goes_quiet)
        return await v.logs.download(1, out, stall_timeout=1.0)

    result = run(sitl.address, go)
    assert result.method == "log+ftp"
    assert out.read_bytes() == (sitl.logs_dir / "00000001.BIN").read_bytes()


def test_resume_after_interruption(sitl: LocalSitl, tmp_path: Path) -> None:
    out = tmp_path / "log1.bin"

    async def interrupted(v: Vehicle):
        task = asyncio.ensure_future(v.logs.download(1, out, method="log"))
        part = out.with_name("log1.bin.part.json")
        while not part.exists():  # the sidecar is written every half second
            await asyncio.sleep(0.02)
        task.cancel()
        with pytest.raises(asyncio.CancelledError):
            await task

    run(sitl.address, interrupted)
    meta = json.loads(out.with_name("log1.bin.part.json").read_text())
    assert meta["identity"]["size"] == SIZE and meta["ranges"]
    result = run(sitl.address, lambda v: v.logs.download(1, out, method="log"))
    assert 0 < result.resumed < SIZE
    assert out.read_bytes() == (sitl.logs_dir / "00000001.BIN").read_bytes()


def test_flight_log_served_while_armed_then_downloaded_and_erased(
    sitl: LocalSitl, tmp_path: Path
) -> None:
    def hexagcs(*args: str) -> subprocess.CompletedProcess:
        return subprocess.run(
            [sys.executable, "-m", "hexagcs.cli", "--connect", sitl.address, "logs", *args],
            capture_output=True,
            text=True,
            cwd=tmp_path,
            timeout=60,
        )

    async def armed(v: Vehicle):
        delay = await v.param.get("DISARM_DELAY")
        await v.param.set("DISARM_DELAY", 0)  # armed on the ground until disarmed
        await v.action.arm()  # starts log 2
        try:
            # The log being written is listed and served, up to the request: it grows.
            first = (await v.logs.list())[-1]
            await v.telemetry.sleep(1.0, timeout=10.0)
            later = (await v.logs.list())[-1]
            assert v.telemetry.armed and first.id == later.id == 2
            assert later.size > first.size > 0, (first, later)
            got = await v.logs.fetch_range(later, 0, later.size)
            assert got == (sitl.logs_dir / "00000002.BIN").read_bytes()[: later.size]
            with pytest.raises(RefusedError, match="disarm first"):
                await v.logs.erase()
        finally:
            await v.action.disarm()
            await v.param.set("DISARM_DELAY", delay)

    run(sitl.address, armed)
    r = hexagcs("list", "--json")
    assert r.returncode == 0, r.stderr
    ids = [e["id"] for e in json.loads(r.stdout)]
    assert ids == [1, 2]
    r = hexagcs("download", "2", "--json")
    assert r.returncode == 0, r.stderr
    result = json.loads(r.stdout)
    got = Path(tmp_path / result["path"]).read_bytes()
    assert got == (sitl.logs_dir / "00000002.BIN").read_bytes() and got[:3] == b"\xa3\x95\x80"
    assert result["path"].startswith("hexagcs-logs") and result["path"].endswith("log2.bin")
    r = hexagcs("erase")
    assert r.returncode == 0, r.stderr
    assert json.loads(hexagcs("list", "--json").stdout) == []
