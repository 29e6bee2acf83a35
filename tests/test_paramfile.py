"""MAVProxy .param files."""

import os

import pytest

from hexagcs import paramfile
from hexagcs.errors import FileFormatError


def test_load_accepts_mavproxy_variants(tmp_path):
    p = tmp_path / "a.param"
    p.write_text(
        "# a comment\n"
        "\n"
        "ATC_RAT_RLL_P    5.018283\n"
        "ATC_RAT_RLL_I,13.9   # trailing comment\n"
        "  LOG_BITMASK 0x1F\n"
        "SMALL -1.5e-3\n"
        "NEG_HEX -0x10\n"
    )
    assert paramfile.load(p, integer_names={"LOG_BITMASK", "NEG_HEX"}) == {
        "ATC_RAT_RLL_P": 5.018283,
        "ATC_RAT_RLL_I": 13.9,
        "LOG_BITMASK": 31.0,
        "SMALL": -0.0015,
        "NEG_HEX": -16.0,
    }


@pytest.mark.parametrize(
    "line, why",
    [
        ("ATC_RAT_RLL_P", "expected 'NAME VALUE'"),
        ("A 1 2", "expected 'NAME VALUE'"),
        ("A x1", "bad value"),
        ("A nan", "bad value"),
        ("A 0xZZ", "bad value"),
        ("A 1_000", "bad value '1_000' for A (not a decimal number)"),
        ("A inf", "bad value 'inf' for A (not a decimal number)"),
        ("A -Infinity", "not a decimal number"),
        ("A 1e400", "bad value '1e400' for A (out of range)"),
        ("A 0x10", "hex values only for integer parameters of the vehicle"),
        ("A 1.5.2", "not a decimal number"),
        ("THIS_NAME_IS_TOO_LONG 1", "bad parameter name"),
        ("BAD-NAME 1", "bad parameter name"),
    ],
)
def test_errors_name_file_and_line(tmp_path, line, why):
    p = tmp_path / "bad.param"
    p.write_text("# header\nGOOD 1\n" + line + "\n")
    with pytest.raises(FileFormatError) as exc:
        paramfile.load(p)
    msg = str(exc.value)
    assert msg.startswith(f"{p}:3: ") and why in msg and "\n" not in msg
    assert exc.value.exit_code == 5


def test_duplicate_and_unreadable(tmp_path):
    with pytest.raises(FileFormatError, match=r"x.param:3: A given twice \(first at line 1\)"):
        paramfile.loads("A 1\nB 2\nA 3\n", "x.param")
    with pytest.raises(FileFormatError, match="cannot read"):
        paramfile.load(tmp_path / "missing.param")
    (tmp_path / "bin.param").write_bytes(b"\xff\xfe\x00")
    with pytest.raises(FileFormatError, match="not a text file"):
        paramfile.load(tmp_path / "bin.param")


def test_save_format_sorted_and_atomic(tmp_path):
    p = tmp_path / "out.param"
    p.write_text("OLD 1\n")
    paramfile.save(p, {"ZED": 2, "ALPHA": -0.5, "TINY": 1.234567e-7}, ["made by a test"])
    assert p.read_text() == (
        "# made by a test\n"
        "ALPHA            -0.500000\n"
        "TINY             1.234567e-07\n"
        "ZED              2.000000\n"
    )
    assert os.listdir(tmp_path) == ["out.param"]  # no temporary file left behind
    assert paramfile.load(p) == {"ALPHA": -0.5, "TINY": 1.234567e-7, "ZED": 2.0}
    with pytest.raises(ValueError):
        paramfile.dumps({"SEVENTEEN_CHARS_X": 1})


def test_save_failure_keeps_old_file(tmp_path):
    p = tmp_path / "keep.param"
    p.write_text("OLD 1\n")
    with pytest.raises(ValueError):
        paramfile.save(p, {"OK": 1, "BAD": float("inf")})
    assert p.read_text() == "OLD 1\n"
    with pytest.raises(FileFormatError, match="cannot write"):
        paramfile.save(p / "sub.param", {"OK": 1})  # a file is not a directory


def test_diff():
    a = {"A": 1.0, "B": 0.0000004, "C": 400.0, "D": 1.0}
    b = {"A": 1.0, "B": 0.0, "C": 400.0001, "E": 2.0}
    assert paramfile.diff(a, b) == [("D", 1.0, None), ("E", None, 2.0)]
    assert paramfile.diff(a, b, tol=1e-8) == [
        ("B", 0.0000004, 0.0),
        ("C", 400.0, 400.0001),
        ("D", 1.0, None),
        ("E", None, 2.0),
    ]


def test_hex_only_for_the_integer_parameters_named():
    text = "LOG_BITMASK 0x1F\nATC_RAT_RLL_P 0x10\n"
    with pytest.raises(FileFormatError, match=r"x.param:2: bad value '0x10' for ATC_RAT_RLL_P"):
        paramfile.loads(text, "x.param", integer_names={"LOG_BITMASK"})
    assert paramfile.loads(text, integer_names={"LOG_BITMASK", "ATC_RAT_RLL_P"}) == {
        "LOG_BITMASK": 31.0,
        "ATC_RAT_RLL_P": 16.0,
    }
