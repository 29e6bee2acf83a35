"""The ground-side DataFlash reader against pymavlink's DFReader, on a real ArduCopter log."""

from __future__ import annotations

import math
import random
from pathlib import Path

import numpy as np
import pytest
from pymavlink import DFReader

from hexagcs.logfiles import LogError, dataflash, kind_of, read_params
from sitl.dataflash import DataFlashWriter

DATA = Path(__file__).parent / "data"
REAL = DATA / "arducopter_4.3.7_quad_auto.bin"


def dfreader_values(path: Path) -> tuple[dict[str, dict[str, list]], DFReader.DFReader_binary]:
    """Every record's every field as DFReader gives it, by message type and column."""
    r = DFReader.DFReader_binary(str(path))
    out: dict[str, dict[str, list]] = {}
    while (m := r.recv_msg()) is not None:
        if m.get_type() == "FMT":
            continue
        cols = out.setdefault(m.get_type(), {c: [] for c in m._fieldnames})
        for c in m._fieldnames:
            cols[c].append(getattr(m, c))
    return out, r


def same(mine: np.ndarray, theirs: list) -> bool:
    """Value for value and of the same Python type (NaN equal to NaN)."""
    if len(mine) != len(theirs):
        return False
    for a, b in zip(mine.tolist(), theirs, strict=True):
        if hasattr(b, "tolist"):
            b = b.tolist()  # DFReader's array.array for 'a'
        if isinstance(b, float) and math.isnan(b):
            if not (isinstance(a, float) and math.isnan(a)):
                return False
        elif a != b or type(a) is not type(b):
            return False
    return True


def assert_agrees(path: Path, **read_kw) -> dataflash.DataFlashLog:
    theirs, r = dfreader_values(path)
    log = dataflash.read(path, **read_kw)
    assert set(log.messages) == set(theirs)
    for name, cols in theirs.items():
        assert list(log.messages[name]) == list(cols), name
        for col, values in cols.items():
            assert same(log.messages[name][col], values), f"{name}.{col}"
    assert log.params == r.params
    return log


@pytest.fixture(scope="module")
def real() -> tuple[dataflash.DataFlashLog, dict, DFReader.DFReader_binary]:
    theirs, r = dfreader_values(REAL)
    return dataflash.read(REAL), theirs, r


def test_every_field_of_a_real_log_agrees_with_dfreader(real):
    log, theirs, r = real
    assert set(log.messages) == set(theirs)
    for name, cols in theirs.items():
        for col, values in cols.items():
            assert same(log.messages[name][col], values), f"{name}.{col}"
    assert len(log.params) == len(r.params) == 1010
    assert log.params == r.params
    assert log.params["ATC_RAT_RLL_P"] == pytest.approx(0.065)
    assert log.params["LOG_BITMASK"] == 176126


def test_counts_units_and_instances_agree_with_dfreader(real):
    log, theirs, r = real
    assert log.counts == {r.id_to_name[i]: c for i, c in enumerate(r.counts) if c}
    assert log.counts["RATE"] == 1042 and log.counts["PARM"] == 1017
    for name, f in log.formats.items():
        g = r.formats[r.name_to_id[name]]
        assert f.format == g.format and list(f.columns) == g.columns
        assert f.instance == g.instance_field, name
        if g.units is not None:
            assert [f.dfreader_unit(c) for c in f.columns] == g.units, name
    rate = log.topic("RATE")
    assert rate.unit("R") == "deg/s" and rate.scale["R"] == 1.0
    assert rate.unit("TimeUS") == "s" and rate.scale["TimeUS"] == 1e-6
    assert rate.unit("A") == "m/s/s" and rate.scale["A"] == 0.01
    assert log.topic("GPS").instance == "I"
    np.testing.assert_array_equal(rate.t, log.messages["RATE"]["TimeUS"] * 1e-6)


def test_provenance_modes_and_flight_state_of_the_real_log(real):
    log, _, _ = real
    p = log.provenance
    assert (p.autopilot, p.vehicle, p.version, p.frame, p.board) == (
        "ArduPilot", "ArduCopter", "4.3.7", "QUAD/X", "CubeOrange")  # fmt: skip
    assert [(m.name, m.number) for m in log.modes] == [("AUTO", 3)]
    # the log starts armed (it ends with a disarm) and flying between NOT_LANDED and LAND_COMPLETE
    assert log.armed == [(log.t_start, pytest.approx(1492.586716))]
    assert log.airborne == [(pytest.approx(1405.969292), pytest.approx(1492.082377))]
    assert log.notes() == []


def test_only_the_types_asked_for_are_decoded_with_the_same_values(real):
    log_all, _, _ = real
    log = dataflash.read(REAL, types=["RATE"])
    assert set(log.messages) == {"RATE"} | (set(dataflash.ALWAYS) & set(log.counts))
    for col, v in log.messages["RATE"].items():
        np.testing.assert_array_equal(v, log_all.messages["RATE"][col])
    assert log.counts == log_all.counts
    lp = read_params(REAL)
    assert lp.params == log_all.params and lp.provenance == log_all.provenance


def test_corrupt_and_truncated_log_reads_as_dfreader_does(tmp_path):
    rng = random.Random(7)
    raw = bytearray(REAL.read_bytes())
    raw[150_000:150_000] = bytes(rng.randrange(256) for _ in range(97))
    raw[250_000:250_500] = bytes(500)
    raw[300_000:300_000] = b"\xa3\x95\x80" + bytes(20)  # a broken FMT header
    raw = raw[:-7]
    path = tmp_path / "broken.bin"
    path.write_bytes(bytes(raw))
    log = assert_agrees(path)
    assert log.bad_bytes > 600 and log.bad_runs >= 3 and log.truncated_bytes > 0
    assert any("skipped" in n for n in log.notes())


def test_every_format_character_agrees_with_dfreader(tmp_path):
    path = tmp_path / "chars.bin"
    rng = np.random.default_rng(3)

    def fields(chars):
        return [(f"F{c}" if c.isupper() else f"f{c}", c, "-", "-") for c in chars]

    with DataFlashWriter(path) as w:
        w.define("ALLA", fields("abBghHiIfnN"))
        w.define("ALLB", fields("ZcCeELdMqQ"))
        for k in range(20):
            w.write("ALLA", 1000 * k, list(rng.integers(-99, 99, 32)), -5 + k, k, 0.5 * k,
                    -300 + k, 60000 - k, -(2**30) + k, 2**31 + k, 1.25 * k, "ab", f"Name{k}")  # fmt: skip
            w.write("ALLB", 1000 * k, f"text é {k}", -1.25 * k, 3.5 * k, -123456.78, 98765.43,
                    -35.3632621, 1e-300 * k, k % 30, -(2**62) + k, 2**63 + k)  # fmt: skip
    log = assert_agrees(path)
    assert log.counts["ALLA"] == log.counts["ALLB"] == 20


def test_cut_keeps_a_readable_log_with_its_header(tmp_path):
    out = tmp_path / "cut.bin"
    log = dataflash.read(REAL, types=())
    dataflash.cut(REAL, out, ["RATE"], log.t_start + 20, log.t_start + 30)
    small = assert_agrees(out)
    t = small.messages["RATE"]["TimeUS"] * 1e-6
    assert 95 <= t.size <= 105 and t.min() >= log.t_start + 20 and t.max() <= log.t_start + 30
    assert small.params == log.params and set(small.formats) == set(log.formats)


@pytest.mark.parametrize("content", [b"", b"hello world, not a log", b"\xa3\x95" + bytes(300)])
def test_not_a_log_is_a_one_line_error(tmp_path, content):
    path = tmp_path / "x.bin"
    path.write_bytes(content)
    with pytest.raises(LogError) as err:
        dataflash.read(path)
    assert "\n" not in str(err.value) and str(path) in str(err.value)
    with pytest.raises(LogError):
        dataflash.read(tmp_path / "missing.bin")
    if content[:2] != b"\xa3\x95":
        with pytest.raises(LogError):
            kind_of(path)


def test_formats_written_late_are_found_from_the_bytes_that_use_them(tmp_path):
    """ArduCopter writes the FMT of its messages of dynamic ids some 80 kB into the log
    (this file: its first 100 kB and a later stretch of the same flight, joined). Bytes
    from late in the log hold records of types the first 16 kB do not define; their FMT
    records, found where they were written and joined to the head, make a stretch read
    as the whole log reads it."""
    path = DATA / "arducopter_sitl_late_formats.bin"
    raw = path.read_bytes()
    head, later = raw[:16384], raw[100_003:]  # a stretch cut anywhere
    names = {t: r[5:9].rstrip(b"\0").decode() for t, r in dataflash.format_records(raw).items()}
    undefined = dataflash.unknown_types(head + later)
    assert {"ESCX", "SIM2"} <= {names[t] for t in undefined}, undefined
    assert not set(undefined) & dataflash.defined_types(head)
    esc = next(t for t, n in names.items() if n == "ESCX")
    assert dataflash.header_counts(later)[esc] > 100 and dataflash.header_counts(head)[esc] == 0

    recs = dataflash.format_records(raw[16384:100_000])  # where ArduCopter wrote them
    assert set(undefined) <= set(recs)
    described = head[: dataflash.whole_records_end(head)] + b"".join(recs[t] for t in undefined)
    full = dataflash.read(path, ["ESCX", "RATE"]).messages
    for joined, has_escx in ((described, True), (head, False)):
        log, t0, _ = dataflash.stitch(joined, later)
        (tmp_path / "s.bin").write_bytes(log)
        part = dataflash.read(tmp_path / "s.bin", ["ESCX", "RATE"])
        assert part.bad_bytes == 0
        assert ("ESCX" in part.messages) == has_escx
        for name in ("ESCX", "RATE") if has_escx else ("RATE",):
            want, got = full[name], part.messages[name]
            sel = want["TimeUS"] * 1e-6 >= t0 + 0.05
            late = got["TimeUS"] * 1e-6 >= t0 + 0.05
            assert sel.sum() == late.sum() > 10, name
            for col, v in want.items():
                assert np.array_equal(v[sel], got[col][late]), (name, col)
