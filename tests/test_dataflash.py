"""DataFlash log writer: logs read back through pymavlink, crash safety, log directory."""

from __future__ import annotations

import io
import os
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

from sitl import dataflash as df
from sitl.dataflash import DataFlashWriter, LogStore, read_log, read_units

ATT_FIELDS = [
    ("DesRoll", "f", "r", "0"),
    ("Roll", "f", "r", "0"),
    ("Yaw", "c", "d"),
    ("Rate", "d", "E", "0"),
]
RCOU_FIELDS = [("C1", "H", "Y", "0"), ("C2", "H", "Y", "0"), ("Thr", "B", "%", "0")]
MIXED_FIELDS = [
    ("I8", "b", "-", "-"),
    ("I16", "h", "-", "-"),
    ("U32", "I", "-", "-"),
    ("I64", "q", "-", "-"),
    ("Lat", "L", "D"),
    ("Alt", "e", "m"),
    ("Spd", "C", "n"),
    ("Big", "E", "m"),
    ("Half", "g", "-", "-"),
    ("Tag", "n", "-", "-"),
    ("Mode", "M", "-", "-"),
]


def _records(path: Path) -> list[tuple[int, bytes]]:
    """Walk a log's records, learning lengths from FMT; fails on a record not yet described."""
    data = path.read_bytes()
    lengths = {df.FMT_ID: df.FMT_LENGTH}
    out = []
    ofs = 0
    while ofs + 3 <= len(data):
        assert data[ofs] == df.HEAD1 and data[ofs + 1] == df.HEAD2, f"bad header at {ofs}"
        mid = data[ofs + 2]
        assert mid in lengths, f"message id {mid} at offset {ofs} used before its FMT"
        n = lengths[mid]
        if ofs + n > len(data):
            break
        rec = data[ofs : ofs + n]
        if mid == df.FMT_ID:
            lengths[rec[3]] = rec[4]
        out.append((mid, rec))
        ofs += n
    return out


def _sample_log(path: Path) -> dict:
    """Write a log with several kinds of message; return what was written."""
    t = np.arange(50, dtype=np.uint64) * 2500 + 10_000
    roll = np.sin(np.arange(50) * 0.1) * 0.3
    params = {"ATC_RAT_RLL_P": 0.135, "LOG_FILE_MAX": 50.0, "SID_F_START_HZ": 0.5}
    with DataFlashWriter(path, time_us=1000) as w:
        w.define("ATT", ATT_FIELDS)
        w.define("RCOU", RCOU_FIELDS)
        w.write_params(params, time_us=1000)
        w.write_message(2000, "hexa SITL log start")
        w.write_mode(3000, 0, 1)
        for i in range(50):
            w.write("ATT", int(t[i]), roll[i] + 0.01, roll[i], 12.34 + i, -1.5 * i)
            w.write("RCOU", int(t[i]) + 1, 1500 + i, 1000.0 + i, i % 101)
        w.write_mode(200_000, 2, 3)
        w.write_message(200_001, "landed")
    return {"t": t, "roll": roll, "params": params}


@pytest.fixture(params=["1", "0"], ids=["fast-index", "python-index"])
def indexer(request, monkeypatch):
    """Read with pymavlink's compiled indexer and with its pure-Python one."""
    from pymavlink import dfindexer

    if request.param == "1" and not dfindexer.available:
        pytest.skip("pymavlink built without its compiled indexer")
    monkeypatch.setenv("PYMAVLINK_FAST_INDEX", request.param)


def test_log_reads_back_through_pymavlink(tmp_path, indexer):
    path = tmp_path / "a.bin"
    ref = _sample_log(path)
    log = read_log(path)

    att = log["ATT"]
    assert list(att) == ["TimeUS", "DesRoll", "Roll", "Yaw", "Rate"]
    np.testing.assert_array_equal(att["TimeUS"], ref["t"])
    np.testing.assert_array_equal(att["Roll"], ref["roll"].astype(np.float32))
    np.testing.assert_array_equal(att["DesRoll"], (ref["roll"] + 0.01).astype(np.float32))
    # 'c' is stored in hundredths; the reader divides the 100 back out.
    np.testing.assert_array_equal(att["Yaw"], np.rint((12.34 + np.arange(50)) * 100) / 100)
    np.testing.assert_array_equal(att["Rate"], -1.5 * np.arange(50))

    rcou = log["RCOU"]
    np.testing.assert_array_equal(rcou["C1"], 1500 + np.arange(50))
    np.testing.assert_array_equal(rcou["C2"], 1000 + np.arange(50))  # floats rounded to int
    assert rcou["C1"].dtype.kind == "i"

    parm = log["PARM"]
    got = dict(zip(parm["Name"].tolist(), parm["Value"].tolist(), strict=True))
    assert got == {k: float(np.float32(v)) for k, v in ref["params"].items()}
    assert log["MSG"]["Message"].tolist() == ["hexa SITL log start", "landed"]
    mode = log["MODE"]
    assert mode["ModeNum"].tolist() == [0, 2]
    assert mode["Mode"].tolist() == [0, 2]
    assert mode["Rsn"].tolist() == [1, 3]
    assert mode["TimeUS"].tolist() == [3000, 200_000]


def test_units_resolved_by_pymavlink(tmp_path, indexer):
    path = tmp_path / "u.bin"
    _sample_log(path)
    units = read_units(path)
    assert units["ATT"] == {
        "TimeUS": "µs",  # 's' with multiplier 1e-6
        "DesRoll": "rad",
        "Roll": "rad",
        "Yaw": "deg",
        "Rate": "rad/s",
    }
    assert units["RCOU"] == {"TimeUS": "µs", "C1": "us", "C2": "us", "Thr": "%"}


def test_every_type_and_scaling(tmp_path, indexer):
    path = tmp_path / "t.bin"
    arr = np.arange(-16, 16, dtype=np.int16) * 1000
    with DataFlashWriter(path) as w:
        w.define("MIX", MIXED_FIELDS)
        w.define("ARR", [("V", "a", "-", "-"), ("S", "Z", "-", "-"), ("N16", "N", "-", "-")])
        w.write("MIX", 500, -128, -32768, 4_000_000_000, -(2**62), 47.3977419, 584.07, 655.35,
                42_949_672.95, 0.5, "ABCDEFG", 5)  # fmt: skip
        w.write("ARR", 600, arr, "x" * 80, "SIXTEEN_CHARS_OK")
    log = read_log(path)
    mix = log["MIX"]
    assert mix["I8"][0] == -128 and mix["I16"][0] == -32768
    assert mix["U32"][0] == 4_000_000_000 and mix["I64"][0] == -(2**62)
    assert mix["Lat"][0] == 473977419 / 1e7
    assert mix["Alt"][0] == 58407 / 100
    assert mix["Spd"][0] == 655.35
    assert mix["Big"][0] == 4294967295 / 100
    assert mix["Half"][0] == 0.5
    assert mix["Tag"][0] == "ABCD"  # cut to the 4-byte field
    assert mix["Mode"][0] == 5
    np.testing.assert_array_equal(log["ARR"]["V"][0], arr)
    assert log["ARR"]["S"][0] == "x" * 64
    assert log["ARR"]["N16"][0] == "SIXTEEN_CHARS_OK"


def test_mavlogdump_prints_records(tmp_path):
    path = tmp_path / "dump.bin"
    _sample_log(path)
    script = Path(sys.executable).parent / "mavlogdump.py"
    if not script.exists():
        pytest.skip("mavlogdump.py not installed beside the interpreter")
    out = subprocess.run(
        [sys.executable, str(script), "--types", "ATT", str(path)],
        capture_output=True,
        text=True,
        timeout=60,
        check=True,
    ).stdout
    lines = [ln for ln in out.splitlines() if " ATT {" in ln]
    assert len(lines) == 50
    assert "TimeUS : 10000," in lines[0] and "Yaw : 12.34" in lines[0]


def test_fmt_precedes_first_use(tmp_path):
    path = tmp_path / "f.bin"
    _sample_log(path)
    recs = _records(path)  # asserts each id has its FMT before it
    assert recs[0][0] == df.FMT_ID and recs[0][1][3] == df.FMT_ID  # FMT describes itself first
    fmtu_for = set()
    for mid, rec in recs:
        if mid == df.BUILTIN_IDS["FMTU"]:
            fmtu_for.add(rec[11])
        elif mid not in (df.FMT_ID,) and mid not in (
            df.BUILTIN_IDS["UNIT"],
            df.BUILTIN_IDS["MULT"],
        ):
            assert mid in fmtu_for, f"record {mid} before its units"


def test_unused_message_costs_nothing(tmp_path):
    path = tmp_path / "n.bin"
    with DataFlashWriter(path) as w:
        w.define("XXX", [("A", "f")])
    assert b"XXX" not in path.read_bytes()


def test_truncated_log_keeps_complete_records(tmp_path, indexer):
    path = tmp_path / "full.bin"
    _sample_log(path)
    data = path.read_bytes()
    recs = _records(path)
    att_id = df.DataFlashWriter(io.BytesIO()).define("ATT", ATT_FIELDS)
    # Cut inside the 30th ATT record, and at a few other points inside records.
    ends = np.cumsum([len(r) for _, r in recs])
    att_idx = [i for i, (mid, _) in enumerate(recs) if mid == att_id]
    for k in (0, 29, 49):
        i = att_idx[k]
        start = ends[i] - len(recs[i][1])
        for cut in (start + 1, start + 7, ends[i] - 1):
            p = tmp_path / f"cut{cut}.bin"
            p.write_bytes(data[:cut])
            log = read_log(p)
            assert len(log.get("ATT", {}).get("TimeUS", [])) == k
            assert len(log.get("RCOU", {}).get("TimeUS", [])) == k


def test_write_many_matches_write_byte_for_byte(tmp_path):
    n = 300
    rng = np.random.default_rng(1)
    cols = [
        np.arange(n, dtype=np.uint64) * 1000 + 5,
        rng.integers(-128, 128, n).astype(np.int64),
        rng.uniform(-3e4, 3e4, n),  # floats into an int16 field: rounded
        rng.integers(0, 2**32, n, dtype=np.uint64),
        rng.integers(-(2**62), 2**62, n),
        rng.uniform(-90, 90, n),
        rng.uniform(-1e5, 1e5, n),
        rng.uniform(0, 600, n).astype(np.float32),  # float32 input to a scaled field
        np.full(n, 42_949_672.95),
        rng.uniform(-2, 2, n),
        np.array([f"T{i}" for i in range(n)]),
        rng.integers(0, 30, n),
    ]
    cols[2][:3] = [0.5, 1.5, -2.5]  # ties round to even in both paths
    a, b = tmp_path / "a.bin", tmp_path / "b.bin"
    with DataFlashWriter(a) as w:
        w.define("MIX", MIXED_FIELDS)
        w.define("ARR", [("V", "a", "-", "-")])
        for i in range(n):
            w.write("MIX", *[c[i] for c in cols])
        for i in range(5):
            w.write("ARR", i, np.full(32, i))
    with DataFlashWriter(b, flush_bytes=4096) as w:
        w.define("MIX", MIXED_FIELDS)
        w.define("ARR", [("V", "a", "-", "-")])
        w.write_many("MIX", [c[:100] for c in cols])
        labels = w.fields("MIX")
        w.write_many("MIX", {lab: c[100:] for lab, c in zip(labels, cols, strict=True)})
        w.write_many("ARR", [np.arange(5), np.repeat(np.arange(5)[:, None], 32, axis=1)])
    assert a.read_bytes() == b.read_bytes()


def test_values_out_of_range_are_refused():
    w = DataFlashWriter(io.BytesIO())
    w.define("RCOU", RCOU_FIELDS)
    w.define("ATT", ATT_FIELDS)
    with pytest.raises(ValueError, match="C1"):
        w.write("RCOU", 0, 70000, 1000, 0)
    with pytest.raises(ValueError, match="Yaw"):
        w.write("ATT", 0, 0.0, 0.0, 400.0, 0.0)  # 40000 hundredths > int16
    with pytest.raises(ValueError, match="Thr"):
        w.write_many("RCOU", [np.zeros(3, np.uint64), np.zeros(3), np.zeros(3), [1, 2, 300]])
    with pytest.raises(ValueError, match="non-finite"):
        w.write_many("RCOU", [np.zeros(2, np.uint64), [1.0, np.nan], np.zeros(2), np.zeros(2)])
    with pytest.raises(ValueError, match="values for"):
        w.write("RCOU", 0, 1500)
    with pytest.raises(KeyError):
        w.write("NOPE", 0)


def test_definitions_are_checked():
    w = DataFlashWriter(io.BytesIO())
    with pytest.raises(ValueError, match="name"):
        w.define("TOOLONG", [("A", "f")])
    with pytest.raises(ValueError, match="format"):
        w.define("X", [("A", "x")])
    with pytest.raises(ValueError, match="unit"):
        w.define("X", [("A", "f", "@")])
    with pytest.raises(ValueError, match="fields"):
        w.define("X", [(f"A{i}", "f") for i in range(16)])  # 17 with TimeUS
    with pytest.raises(ValueError, match="multiplier"):
        w.define("X", [("A", "c", "d", "0")])
    with pytest.raises(ValueError, match="TimeUS"):
        w.define("X", [("TimeUS", "I")])
    assert w.define("X", [("A", "f")]) == w.define("X", [("TimeUS", "Q", "s", "F"), ("A", "f")])
    with pytest.raises(ValueError, match="differently"):
        w.define("X", [("A", "d")])


def test_flushed_records_survive_a_crash(tmp_path):
    path = tmp_path / "crash.bin"
    code = textwrap.dedent(
        f"""
        import os
        from sitl.dataflash import DataFlashWriter
        w = DataFlashWriter({str(path)!r}, flush_bytes=1 << 20)
        w.define("ATT", [("Roll", "f", "r", "0")])
        for i in range(100):
            w.write("ATT", 1000 + i, i * 0.5)
        w.flush()
        for i in range(100, 150):
            w.write("ATT", 1000 + i, i * 0.5)
        os._exit(3)  # no close, no flush: as if the process had been killed
        """
    )
    r = subprocess.run([sys.executable, "-c", code], timeout=60)
    assert r.returncode == 3
    log = read_log(path)
    np.testing.assert_array_equal(log["ATT"]["TimeUS"], 1000 + np.arange(100))


def test_buffer_drains_at_threshold(tmp_path):
    path = tmp_path / "d.bin"
    w = DataFlashWriter(path, flush_bytes=1000)
    w.define("ATT", ATT_FIELDS)
    for i in range(100):
        w.write("ATT", i + 300, 0.0, 0.0, 0.0, 0.0)
    on_disk = path.stat().st_size
    assert on_disk > 0 and w.size - on_disk < 1000
    assert w.size == on_disk + len(w._buf)
    w.close()
    assert path.stat().st_size == w.size
    with pytest.raises(ValueError, match="closed"):
        w.write("ATT", 0, 0.0, 0.0, 0.0, 0.0)
    w.close()  # idempotent


def test_logstore_numbering_listing_erase(tmp_path):
    store = LogStore(tmp_path / "logs", max_files=3)
    assert store.list() == [] and store.last_log_num() == 0
    for k in range(1, 3):
        w = store.start_log()
        w.define("ATT", [("Roll", "f")])
        w.write("ATT", 1000 * k, 0.1 * k)
        w.close()
        assert (tmp_path / "logs" / f"{k:08d}.BIN").exists()
        assert (tmp_path / "logs" / "LASTLOG.TXT").read_bytes() == f"{k}\r\n".encode()
    listing = store.list()
    assert [e[0] for e in listing] == [1, 2]
    assert all(size == store.path(i).stat().st_size for i, size, _ in listing)
    assert all(abs(mtime - time.time()) < 60 for _, _, mtime in listing)
    assert store.read(2, 0, 3) == bytes((0xA3, 0x95, 128))
    assert store.read(2, 10**9, 10) == b""

    # A new store on the same directory carries on the numbering.
    store = LogStore(tmp_path / "logs", max_files=3)
    store.start_log().close()
    assert store.last_log_num() == 3
    # Starting the next log closes the open one and keeps at most three.
    w4 = store.start_log()
    assert store.current is w4
    w5 = store.start_log()
    assert w4.closed and [e[0] for e in store.list()] == [3, 4, 5]
    with pytest.raises(RuntimeError):
        store.erase_all()
    w5.close()
    store.erase_all()
    assert store.list() == [] and not (tmp_path / "logs" / "LASTLOG.TXT").exists()
    store.start_log().close()
    assert store.ids() == [1]


def test_logstore_lost_lastlog_and_wrap(tmp_path):
    d = tmp_path / "logs"
    store = LogStore(d, max_files=3)
    for _ in range(2):
        store.start_log().close()
    (d / "LASTLOG.TXT").write_text("garbage")
    store.start_log().close()
    assert store.ids() == [1, 2, 3]  # carried on after the highest log present

    # Numbering wraps after the last MAVLink log id; the oldest logs still go first.
    (d / "LASTLOG.TXT").write_text(f"{df.MAX_LOG_ID - 1}\r\n")
    for i in (1, 2, 3):
        store.path(i).unlink()
    for i in (df.MAX_LOG_ID - 2, df.MAX_LOG_ID - 1):
        store.path(i).write_bytes(b"")
    store.start_log().close()  # MAX_LOG_ID
    store.start_log().close()  # wraps to 1, deletes MAX_LOG_ID - 2
    assert store.ids() == [1, df.MAX_LOG_ID - 1, df.MAX_LOG_ID]
    assert store.last_log_num() == 1


def test_params_declared():
    names = {p.name for p in df.PARAMS}
    assert names == {
        "LOG_BACKEND_TYPE",
        "LOG_DISARMED",
        "LOG_FILE_MAX",
        "LOG_RATE_DIV",
        "SIM_LOG_HOLE_MS",
        "SIM_LOG_HOLE_S",
        "SIM_LOG_HOLE_END",
    }
    assert all(len(n) <= 16 for n in names)


def test_empty_file_reads_as_empty(tmp_path):
    p = tmp_path / "e.bin"
    p.write_bytes(b"")
    assert read_log(p) == {} and read_units(p) == {}


def test_bulk_write_speed(tmp_path, capsys):
    """Measure write_many on a 12-field record (reported, not asserted)."""
    n = 400_000
    fields = [(f"F{i}", "f", "r", "0") for i in range(10)] + [("P", "H", "Y", "0")]
    rng = np.random.default_rng(0)
    cols = [np.arange(n, dtype=np.uint64) * 2500]
    cols += [rng.standard_normal(n).astype(np.float32) for _ in range(10)]
    cols += [np.full(n, 1500, np.uint16)]
    w = DataFlashWriter(tmp_path / "speed.bin")
    w.define("RATE", fields)
    t0 = time.perf_counter()
    for k in range(0, n, 50_000):
        w.write_many("RATE", [c[k : k + 50_000] for c in cols])
    w.flush()
    dt = time.perf_counter() - t0
    w.close()
    with capsys.disabled():
        print(
            f"\nwrite_many: {n / dt / 1e6:.1f} M records/s (12 fields, {w.size / dt / 1e6:.0f} MB/s)"
        )
    assert os.path.getsize(tmp_path / "speed.bin") == w.size


def test_fast_reader_matches_pymavlink(tmp_path):
    from sitl.dataflash import read_log, read_log_fast
    from sitl.headless import Scenario, run_scenario

    path = tmp_path / "h.bin"

    def sticks(t):
        s = np.zeros((len(t), 4))
        s[:, 0] = 0.3 * np.sin(t)
        s[:, 3] = 0.5
        return s

    run_scenario(Scenario(duration=4, start_altitude=5, sticks=sticks, log_path=path))
    slow, fast = read_log(path), read_log_fast(path)
    for name in ("ATT", "RATE", "VCTL", "IMU", "SIMT", "RCOU", "SIDD", "MODE", "MSG"):
        assert set(slow[name]) == set(fast[name]), name
        for label in slow[name]:
            a, b = slow[name][label], fast[name][label]
            if a.dtype.kind in "fiu":
                np.testing.assert_allclose(b, a, rtol=1e-6, err_msg=f"{name}.{label}")
            else:
                assert list(a) == list(b)
    # A cut file reads up to its last whole record, like pymavlink.
    cut = tmp_path / "cut.bin"
    cut.write_bytes(path.read_bytes()[:-7])
    assert len(read_log_fast(cut)["SIMT"]["X"]) == len(read_log(cut)["SIMT"]["X"])


def test_log_holes_end_at_sim_log_hole_end(tmp_path):
    # 100 ms of every 500 ms dropped before 1 s of vehicle time, none after; set while the
    # log is open, a later end holds from then on.
    from sitl.dataflash import DataFlashWriter
    from sitl.fast import layout as L
    from sitl.logschema import LogWriter

    t = np.arange(0, 2_000_000, 2500, dtype=np.int64)  # 400 Hz for 2 s
    n = len(t)
    zeros = np.zeros((n, L.R_SIZE)), np.zeros((n, 8)), np.zeros(n), np.zeros(n, dtype=int)

    def logged(path, until_s, later=None):
        w = LogWriter(
            DataFlashWriter(path), 6, hole_ms=100, hole_period_s=0.5, hole_until_s=until_s
        )
        half = n // 2
        w.append_block(t[:half], *(z[:half] for z in zeros))
        if later is not None:
            w.holes(100, 0.5, later)
        w.append_block(t[half:], *(z[half:] for z in zeros))
        w.flush()
        w.w.close()
        return np.asarray(read_log(path)["RATE"]["TimeUS"], dtype=np.int64)

    kept = logged(tmp_path / "a.bin", 1.0)
    before, after = kept[kept < 1_000_000], kept[kept >= 1_000_000]
    assert len(before) == 400 * 4 // 5  # a fifth dropped
    assert len(after) == 400 and np.all(np.diff(after) == 2500)
    always = logged(tmp_path / "b.bin", 0.0)
    assert len(always) == 800 * 4 // 5
    # holes at every time until 1.5 s is set at 1 s
    late = logged(tmp_path / "c.bin", 0.0, later=1.5)
    assert len(late) == 800 - 3 * 40
