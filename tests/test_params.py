"""The parameter registry, validation, persistence and the generated reference."""

import json
import math
import os
from pathlib import Path

import pytest

from sitl import paramdoc
from sitl.fileio import remove_stale_temporaries
from sitl.params import MAX_NAME_LEN, ParamStore, registry


def test_registry_names_units_and_docs():
    decl = registry()
    names = [p.name for p in decl]
    assert len(names) == len(set(names)) > 50
    for p in decl:
        assert len(p.name) <= MAX_NAME_LEN and p.doc
        assert p.min <= p.default <= p.max


def test_store_refuses_bad_values(tmp_path):
    s = ParamStore(tmp_path / "p.json")
    assert "unknown" in s.set("NO_SUCH_PARAM", 1.0)
    assert "outside" in s.set("ANGLE_MAX", 500.0)
    assert "finite" in s.set("ANGLE_MAX", math.nan)
    assert "finite" in s.set("ANGLE_MAX", math.inf)
    assert "integer" in s.set("FRAME_CLASS", 2.5)
    assert s["ANGLE_MAX"] == 25.0
    assert s.set("ANGLE_MAX", 30.0) is None


def test_store_persists_and_recovers_from_corrupt_file(tmp_path):
    path = tmp_path / "p.json"
    s = ParamStore(path)
    s.set("ATC_RAT_RLL_P", 12.5)
    assert ParamStore(path)["ATC_RAT_RLL_P"] == 12.5
    path.write_text('{"ATC_RAT_RLL_P": 3.0, "ANGLE_MAX": 9999}')  # one bad value
    again = ParamStore(path)
    assert again.load_error and "corrupt" in again.load_error
    assert again["ATC_RAT_RLL_P"] == 10.0  # never half-loaded
    assert (tmp_path / "p.json.corrupt").exists()
    path.write_text("{not json")
    assert ParamStore(path).load_error


def test_no_temporary_files_left_behind(tmp_path):
    s = ParamStore(tmp_path / "p.json")
    for i in range(5):
        s.set("ATC_RAT_RLL_P", 10.0 + i)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["p.json"]
    assert json.loads((tmp_path / "p.json").read_text())["ATC_RAT_RLL_P"] == 14.0


def test_failed_write_leaves_no_temporary_and_keeps_the_old_file(tmp_path, monkeypatch):
    s = ParamStore(tmp_path / "p.json")
    s.set("ATC_RAT_RLL_P", 11.0)

    def broken_fsync(fd):
        raise OSError("disk full")

    monkeypatch.setattr(os, "fsync", broken_fsync)
    with pytest.raises(OSError, match="disk full"):
        s.set("ATC_RAT_RLL_P", 12.0)
    monkeypatch.undo()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["p.json"]
    assert json.loads((tmp_path / "p.json").read_text())["ATC_RAT_RLL_P"] == 11.0


def test_stale_temporaries_are_removed_and_nothing_else(tmp_path):
    target = tmp_path / "params.json"
    target.write_text("{}")
    keep = [target, tmp_path / "params.json.corrupt", tmp_path / ".other.json.x"]
    for f in keep[1:]:
        f.write_text("x")
    stale = [tmp_path / ".params.json.abc123", tmp_path / ".params.json.q"]
    for f in stale:
        f.write_text("{half")
    removed = remove_stale_temporaries(target)
    assert sorted(removed) == sorted(stale)
    assert all(f.exists() for f in keep) and not any(f.exists() for f in stale)


def test_parameter_reference_is_current():
    committed = Path(__file__).parent.parent / "docs" / "parameters.md"
    assert committed.read_text() == paramdoc.render(), "run: python -m sitl.paramdoc"
