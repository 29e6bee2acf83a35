"""Manoeuvre signals and datasets cut from an onboard log."""

from pathlib import Path

import numpy as np
import pytest
from scipy import signal as sps

from hexagcs.autopilots import HexaSitl
from hexagcs.autopilots.hexa_sitl import HEXA_SITL_SIGNALS
from hexagcs.campaigns.datasets import (
    Window,
    cut,
    excitation_runs,
    longest_unrecorded_s,
    saturated_fraction,
    saturation_warnings,
    write_datasets,
)
from hexagcs.campaigns.manoeuvres import onboard_params, signal, stick_value, to_si
from hexagcs.campaigns.mission import load_mission
from hexagcs.logfiles.dataflash import read_messages
from sitl.dataflash import read_log
from sitl.headless import Scenario, merged_params, run_scenario

MISSIONS = Path(__file__).parent.parent / "missions"


def test_onboard_params_are_valid_vehicle_values():
    params = merged_params({})
    m = load_mission(MISSIONS / "thesis_sim.toml")
    for man in m.manoeuvres:
        for name in onboard_params(man, HexaSitl()):
            assert name in params
        merged_params(onboard_params(man, HexaSitl()))  # each value inside its declared range
        v = stick_value(man, man.amplitude, params, HexaSitl())
        assert 0 < v <= 1


def _fly_smoke(tmp_path, rate_hz=None, params=None):
    m = load_mission(MISSIONS / "smoke.toml")
    sched = m.schedule()
    t0 = 2.0

    def exc(t):
        v = np.zeros(len(t))
        a = np.zeros(len(t))
        for man, s in sched:
            sel = (t >= t0 + s) & (t < t0 + s + man.length_s)
            v[sel] = to_si(man, signal(man, t[sel] - t0 - s, np.random.default_rng(0)))
            a[sel] = man.sid_axis
        return v, a

    log = tmp_path / "smoke.bin"
    run_scenario(
        Scenario(
            duration=20,
            start_altitude=5,
            excitation=exc,
            log_path=log,
            params={"SIM_SENS_NOISE": 0, **(params or {})},
        )
    )
    # Rough windows, as a runner that only knows when it asked would give them.
    windows = [
        Window(man, int((t0 + s - 0.5) * 1e6), int((t0 + s + man.length_s + 0.5) * 1e6))
        for man, s in sched
    ]
    if rate_hz is not None:
        m = type(m)(**{**m.__dict__, "rate_hz": rate_hz})
    return m, log, windows


def test_datasets_from_log(tmp_path):
    m, log, windows = _fly_smoke(tmp_path)
    runs = excitation_runs(read_log(log), HEXA_SITL_SIGNALS)
    assert [r[0] for r in runs] == [man.sid_axis for man in m.manoeuvres]
    summary = write_datasets(log, windows, m, tmp_path / "datasets", 100.0, HEXA_SITL_SIGNALS)
    assert [s["manoeuvre"] for s in summary] == ["roll_chirp", "roll_doublet"]
    # Snapped to the logged excitation: the chirp window is its exact length.
    chirp = summary[0]
    assert (chirp["end_us"] - chirp["start_us"]) * 1e-6 == pytest.approx(
        m.manoeuvres[0].length_s, abs=0.05
    )
    est = np.load(tmp_path / "datasets" / "roll_est.npz")
    val = np.load(tmp_path / "datasets" / "roll_val.npz")
    assert str(est["use"]) == "estimation" and str(val["use"]) == "validation"
    assert len(est["t"]) == pytest.approx(m.manoeuvres[0].length_s * m.rate_hz, abs=2)
    # Cut at the mission's rate from the 60 Hz loop, which held u: identification needs both.
    assert float(est["rate_hz"]) == m.rate_hz and float(est["hold_hz"]) == pytest.approx(
        60.0, rel=1e-3
    )
    # The measured rate is the true rate seen through the 20 Hz gyro filter.
    assert np.corrcoef(est["y"], est["y_true"])[0, 1] > 0.99
    # The excitation holds its energy in the chirp band.
    f, pee = sps.welch(est["exc"], fs=m.rate_hz, nperseg=min(512, len(est["exc"])))
    band = (f > 0.2) & (f < 4.5)
    assert np.sum(pee[band]) > 0.8 * np.sum(pee)
    csv = (tmp_path / "datasets" / "roll_chirp.csv").read_text().splitlines()
    assert csv[0].startswith("# units:") and csv[2] == "t,u,y,angle,ref,exc,y_true,recorded"
    assert np.all(est["recorded"] == 1.0)  # hexa-sitl's log keeps every record


def test_samples_interpolated_across_dropped_records_are_marked(tmp_path):
    # A log that lost 50 ms of the loop's records in the middle of the doublet (as a full
    # log buffer drops them): the dataset keeps its time base, and says which samples are
    # a straight line across the hole rather than what was flown.
    m, path, windows = _fly_smoke(tmp_path, rate_hz=60.0)  # the loop's rate
    log = read_messages(path, HEXA_SITL_SIGNALS.messages())
    w = windows[1]
    msg = HEXA_SITL_SIGNALS.u["roll"][0]
    t_us = np.asarray(log[msg]["TimeUS"], dtype=np.int64)
    hole_start = (w.start_us + w.end_us) // 2
    keep = ~((t_us > hole_start) & (t_us < hole_start + 50_000))
    holed = {**log, msg: {k: np.asarray(v)[keep] for k, v in log[msg].items()}}
    full = cut(log, w, m.rate_hz, HEXA_SITL_SIGNALS)
    cut_holed = cut(holed, w, m.rate_hz, HEXA_SITL_SIGNALS)
    assert len(cut_holed["t"]) == len(full["t"])
    dt = 1.0 / m.rate_hz
    assert np.all(full["recorded"] == 1.0)
    assert longest_unrecorded_s(cut_holed["recorded"], dt) == pytest.approx(0.05, abs=1.5 * dt)
    missing = np.flatnonzero(cut_holed["recorded"] == 0.0)
    assert np.all(np.diff(missing) == 1)  # one hole, where it was cut
    hole_t = (hole_start - int(t_us[(t_us >= w.start_us)][0])) * 1e-6
    assert cut_holed["t"][missing[0]] == pytest.approx(hole_t, abs=1.5 * dt)
    # Resampled to 20 Hz, the samples that draw on the hole are marked as well.
    slow = cut(holed, w, 20.0, HEXA_SITL_SIGNALS)["recorded"]
    assert 1 <= np.count_nonzero(slow == 0.0) <= 3
    assert np.all(cut(log, w, 20.0, HEXA_SITL_SIGNALS)["recorded"] == 1.0)


def test_datasets_resampled_to_mission_rate(tmp_path):
    m, log, windows = _fly_smoke(tmp_path, rate_hz=50.0)
    write_datasets(log, windows, m, tmp_path / "d", 100.0, HEXA_SITL_SIGNALS)
    est = np.load(tmp_path / "d" / "roll_est.npz")
    assert np.diff(est["t"])[0] == pytest.approx(0.02)
    assert len(est["t"]) == pytest.approx(m.manoeuvres[0].length_s * 50, abs=3)


def test_saturated_fraction_counts_samples_at_the_limit():
    u = np.array([0.0, 99.0, 100.0, -100.0, 50.0])
    assert saturated_fraction(u, 100.0) == pytest.approx(0.4)
    assert saturated_fraction(u, 200.0) == 0.0
    assert saturated_fraction(np.array([]), 100.0) == 0.0


def test_datasets_report_time_at_the_output_limit(tmp_path):
    # The smoke chirp adds 15 % to the roll output: with the output limited to 8 % the
    # loop spends over a tenth of the sweep at the limit, with the default 100 % never.
    m, log, windows = _fly_smoke(tmp_path, params={"ATC_OUT_MAX": 8.0})
    low = write_datasets(log, windows, m, tmp_path / "low", 8.0, HEXA_SITL_SIGNALS)
    assert low[0]["saturated"] > 0.1
    (line, *_) = saturation_warnings(low, 8.0, 0.05)
    assert line.startswith("roll_chirp: the roll virtual control sat at its ±8 % limit")
    m, log, windows = _fly_smoke(tmp_path)
    normal = write_datasets(log, windows, m, tmp_path / "normal", 100.0, HEXA_SITL_SIGNALS)
    assert [d["saturated"] for d in normal] == [0.0, 0.0]
    assert saturation_warnings(normal, 100.0, 0.05) == []
