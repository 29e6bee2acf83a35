import control as ct
import numpy as np
import pytest

from hexagcs.ident.errors import IdentError
from hexagcs.ident.pipeline import identify, parse_orders
from hexagcs.ident.report import write_report
from hexagcs.ident.synthetic import YAW_RATE_TF, exp_chirp, plant_data

TS = 1 / 60


@pytest.fixture(scope="module")
def roll():
    est = plant_data(exp_chirp(0.1, 5, 90, 60, seed=0), TS, noise_std=0.002, seed=1, axis="roll")
    val = plant_data(exp_chirp(0.1, 5, 45, 60, seed=2), TS, noise_std=0.002, seed=3, axis="roll")
    return est, val


@pytest.fixture(scope="module")
def auto(roll):
    est, val = roll
    return identify(est, validation=val, detrend=None, truth=ct.tf([8.649], [1, 4.303, 0.6024]))


def test_identify_tries_four_structures_and_picks_orders(auto):
    names = [m.name for m in auto.models]
    assert names[:3] == ["arx(2,2,1)", "armax(2,2,1,1)", "oe(2,2,1)"]
    assert names[3].startswith("process(P2")
    for m in auto.models:
        assert m.fit_sim > 98 and m.fit_pred > 98 and m.k_pred == 5
        assert m.continuous is not None
        assert auto.truth[m.name].mag_max_db < 0.5
    assert auto.best.fit_sim == max(m.fit_sim for m in auto.models)
    assert set(auto.selection) >= {"arx", "armax", "process"}
    arx_model = auto.models[0]
    assert arx_model.continuous.den == pytest.approx([1, 4.303, 0.6024], rel=0.02)


def test_given_orders_are_used(roll):
    est, val = roll
    r = identify(est, "arx", [3, 2, 1], validation=val, detrend=None)
    assert [m.name for m in r.models] == ["arx(3,2,1)"]
    r = identify(est, ["oe", "process"], {"oe": [2, 2, 1], "process": "P1"}, validation=val,
                 detrend=None)  # fmt: skip
    assert [m.name for m in r.models] == ["oe(2,2,1)", "process(P1)"]


def test_without_validation_the_record_is_split(roll):
    est, _ = roll
    r = identify(est, "arx", [2, 2, 1], detrend=None)
    assert r.est.N == round(est.N * 2 / 3) and r.est.N + r.val.N == est.N


def test_yaw_defaults_to_a_2_hz_low_pass():
    num, den = YAW_RATE_TF
    d = plant_data(exp_chirp(0.1, 2, 60, 60, seed=5), TS, num, den, axis="yaw")
    r = identify(d, "arx", [2, 2, 1], detrend=None)
    assert r.cutoff_hz == 2.0 and r.band_hz == (0.1, 2.0)


def test_bad_orders_and_structures(roll):
    est, val = roll
    with pytest.raises(IdentError, match="arx takes 3 orders"):
        identify(est, "arx", [2, 2], validation=val)
    with pytest.raises(IdentError, match="unknown model structure"):
        identify(est, "narx", validation=val)
    with pytest.raises(IdentError, match="several structures"):
        identify(est, ["arx", "oe"], [2, 2, 1], validation=val)
    assert parse_orders("bj", [2, 1, 1, 2, 1]) == {"nb": 2, "nc": 1, "nd": 1, "nf": 2, "nk": 1}
    with pytest.raises(IdentError, match="non-negative"):
        parse_orders("oe", [2, -1, 1])


def test_report_writes_markdown_and_all_figures(tmp_path, auto):
    path = write_report([auto], tmp_path, {"roll": ct.tf([8.649], [1, 4.303, 0.6024])})
    text = path.read_text()
    figs = ["psd", "coherence", "compare", "residuals", "bode", "pz"]
    for name in figs:
        png = tmp_path / f"{name}_roll.png"
        assert png.stat().st_size > 1000
        assert f"({png.name})" in text
    assert "| arx(2,2,1)" in text and "(best)" in text and "max mag err dB" in text


def test_process_alone_picks_its_type_without_arx_orders(roll):
    est, val = roll
    r = identify(est, "process", validation=val, detrend=None)
    assert len(r.models) == 1 and r.models[0].name.startswith("process(P2")
    assert r.models[0].fit_sim > 98
    assert "arx" not in r.selection and len(r.selection["process"]) >= 5


def test_bode_phases_share_one_branch():
    from hexagcs.ident.report import _phase_deg

    f = np.geomspace(0.05, 20, 200)
    h = np.exp(1j * np.radians(190.0 - 10.0 * f))  # unwrapped from +190° at the start
    ph = _phase_deg(h, f, 0.1)
    assert -180.0 <= ph[np.argmin(np.abs(f - 0.1))] <= 180.0
    assert ph[0] == pytest.approx(190.0 - 0.5 - 360.0)
    assert np.all(np.abs(np.diff(ph)) < 10)  # still unwrapped: no jumps of 360°
