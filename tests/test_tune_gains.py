"""Continuous gains → onboard parameters, and the gains file."""

import pytest

from hexagcs import paramfile
from hexagcs.errors import UsageError
from hexagcs.tune.dominant_poles import design
from hexagcs.tune.gains import (
    DEFAULTS,
    gains_from_params,
    onboard_gains,
    refusals,
    write_gains_file,
)
from hexagcs.tune.plant import Plant

THESIS = Plant((0.0003662, 8.649), (1.0, 4.303, 0.6024))


def test_vehicle_defaults():
    assert DEFAULTS["ATC_RAT_RLL_P"] == 10 and DEFAULTS["ATC_RAT_PIT_D"] == 20
    assert DEFAULTS["ATC_RAT_YAW_P"] == 60 and DEFAULTS["ATC_RAT_YAW_D"] == 120
    assert DEFAULTS["ATC_RAT_RLL_I"] == 0 and DEFAULTS["ATC_RAT_RLL_MU"] == 0.001
    assert DEFAULTS["ATC_OUT_MAX"] == 100 and DEFAULTS["SCHED_LOOP_HZ"] == 60


def test_mapping_is_one_to_one_with_filter_from_tf():
    g = onboard_gains(5.02, 13.89, 0.66, "pitch", tf=0.04, imax=15.0, spw=0.0, spp=0.7)
    assert g.params() == {
        "ATC_RAT_PIT_P": 5.02,
        "ATC_RAT_PIT_I": 13.89,
        "ATC_RAT_PIT_D": 0.66,
        "ATC_RAT_PIT_MU": pytest.approx(0.04 / 0.66),
        "ATC_RAT_PIT_IMAX": 15.0,
        "ATC_RAT_PIT_SPW": 0.0,
        "ATC_RAT_PIT_SPP": 0.7,
    }
    assert g.tf == pytest.approx(0.04)
    assert onboard_gains(1, 1, 1, "YAW").params()["ATC_RAT_YAW_MU"] == pytest.approx(2 / 60)
    assert onboard_gains(1, 1, 0, "roll").mu == DEFAULTS["ATC_RAT_RLL_MU"]  # no D: MU moot


def test_refusals_follow_the_vehicle_ranges():
    assert refusals(onboard_gains(5, 13, 0.6, "roll")) == []
    bad = refusals(onboard_gains(5, -1, 0.6, "roll"))
    assert len(bad) == 1 and "ATC_RAT_RLL_I" in bad[0]
    with pytest.raises(UsageError):
        onboard_gains(1, 1, 1, "thrust")
    with pytest.raises(UsageError):
        onboard_gains(1, 1, 1, "roll", spw=2)
    with pytest.raises(UsageError):
        onboard_gains(1, 1, 1, "roll", spp=-0.1)


def test_gains_file_round_trip(tmp_path):
    d = design(THESIS, -2 + 4j, 3)
    g = onboard_gains(d.kp, d.ki, d.kd, "roll")
    path = tmp_path / "roll.param"
    write_gains_file(path, g, ["design: lambda = -2+/-4j, m = 3", "PM 55.4 deg"])
    text = path.read_text()
    assert text.startswith("# design: lambda = -2+/-4j, m = 3\n# PM 55.4 deg\n")
    assert "ATC_RAT_RLL_P    5.018283\n" in text
    loaded = paramfile.load(path)
    assert paramfile.diff(loaded, g.params()) == []
    back = gains_from_params(loaded, "roll")
    assert back.p == pytest.approx(d.kp, abs=1e-6)
    assert back.i == pytest.approx(d.ki, abs=1e-6)
    assert back.d == pytest.approx(d.kd, abs=1e-6)
    assert back.tf == pytest.approx(2 / 60, rel=1e-4)
    assert (back.imax, back.spw) == (g.imax, g.spw)
