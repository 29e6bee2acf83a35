"""``hexagcs filters``: spectra, peaks, re-filtering and the recommendation, on the real
ArduCopter flight's gyro batches and on synthetic motor noise with a known answer."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from scipy import signal

from hexagcs.autopilots import ArduCopter
from hexagcs.cli import main
from hexagcs.filters import analysis, digital, filterset, logdata, report, spectra

DATA = Path(__file__).parent / "data"
#: ArduCopter's filter model: which filters run at which rate.
ARDUPILOT = ArduCopter().filter_model()
REAL = DATA / "arducopter_4.3.7_quad_gyro_batches.bin"
FS = 2000.0


@pytest.fixture(scope="module")
def real():
    return report.analyse(REAL, crossover_hz=10.0)


def test_real_log_batches_are_read_as_post_filter(real):
    rep, work = real
    assert rep["source"] == "batch sampler (ISBH/ISBD)"
    # INS_LOG_BAT_OPT 2: every batch is post-filter
    assert rep["batches"] == {"pre_filter": 0, "post_filter": 71}
    assert rep["sample_rate_hz"] == pytest.approx(2004.1, abs=0.5)
    assert rep["resolution_hz"] == pytest.approx(2004.1 / 1024, abs=0.01)
    assert all(len(b.xyz) == 1024 for b in work["g"].batches)
    assert rep["prediction"]["available"] is False
    assert "INS_LOG_BAT_OPT 4" in rep["prediction"]["why"]


def test_real_log_motor_harmonics_and_fixed_resonance(real):
    rep, _ = real
    t = rep["throttle"]
    f0 = [b["fundamental_hz"] for b in t["bins"]]
    assert all(54.0 <= f <= 64.0 for f in f0), f0
    # the fundamental rises with throttle, but far slower than the sqrt a throttle notch assumes
    assert f0[-1] > f0[0]
    assert 0.0 < t["fundamental_exponent"] < 0.35
    orders = {h["order"]: [p["f_hz"] for p in h["points"]] for h in t["harmonics"]}
    assert {1, 2, 3} <= set(orders)
    assert all(112.0 <= f <= 130.0 for f in orders[2])
    # the 98 Hz peak stays where the motors' move: a frame resonance
    assert any(95.0 <= f <= 101.0 for f in t["fixed_resonances_hz"])


def test_real_log_current_notch_attenuation(real):
    rep, work = real
    current = work["current"]
    assert [n.freq_hz for n in current.notches] == [110.0]
    assert current.notches[0].harmonics == 3 and current.gyro_lpf_hz == 20.0
    lpf_only = filterset.FilterSet(ARDUPILOT, current.gyro_rate_hz, 400.0, gyro_lpf_hz=20.0)
    rows = rep["current"]["peaks"]
    firsts = [r for r in rows if r["kind"] == "motor harmonic 1"]
    seconds = [r for r in rows if r["kind"] == "motor harmonic 2"]
    assert firsts and seconds
    for r in firsts:  # the notch at 110 Hz leaves the fundamental to the low-pass alone
        lpf = lpf_only.gyro_gain_db([r["f_hz"]], r["throttle"])[0]
        assert r["current_gain_db"] == pytest.approx(lpf, abs=1.5)
        assert -22.0 < r["current_gain_db"] < -16.0
    for r in seconds:  # ...and takes the second harmonic well below what the low-pass does
        lpf = lpf_only.gyro_gain_db([r["f_hz"]], r["throttle"])[0]
        assert r["current_gain_db"] < lpf - 8.0
        assert r["pre_is_estimate"] and r["pre_db"] == pytest.approx(
            r["logged_db"] - r["current_gain_db"]
        )


def test_real_log_recommendation(real):
    rep, work = real
    p = rep["recommended"]["params"]
    assert 54.0 <= p["INS_HNTCH_FREQ"] <= 64.0  # on the fundamental, not its second harmonic
    assert p["INS_HNTCH_HMNCS"] & 0b111 == 0b111
    assert p["INS_HNTCH_ATT"] == 40.0 and p["INS_HNTCH_ENABLE"] == 1
    # a post-filter log cannot show what the current low-pass took: raised at most twice
    assert 15.0 <= p["INS_GYRO_FILTER"] <= 40.0
    assert p["ATC_RAT_RLL_FLTD"] == pytest.approx(p["INS_GYRO_FILTER"] / 2)
    # the fundamental gets more than 10 dB more than it does today
    for r in rep["recommended"]["peaks"]:
        if r["kind"] == "motor harmonic 1":
            assert r["recommended_gain_db"] < r["current_gain_db"] - 10.0
    # throttle-referenced candidates carry the hover throttle as their reference
    throttle = [c for c in rep["recommended"]["notch_choice"] if c["params"]["INS_HNTCH_MODE"] == 1]
    assert throttle and all(
        c["params"]["INS_HNTCH_REF"] == pytest.approx(rep["hover"]["throttle"], abs=1e-4)
        for c in throttle
    )
    lag = rep["phase_lag_deg"]
    for name in ("current", "recommended"):
        assert lag[name]["d"]["total"] > lag[name]["feedback"]["total"] > 0
    # today's 20 Hz low-pass costs 43 deg at 10 Hz (a second-order Butterworth at half its cutoff)
    assert lag["current"]["feedback"]["by_filter"]["gyro low-pass"] == pytest.approx(43.3, abs=0.3)


def test_cli_writes_json_and_figures(tmp_path, capsys):
    assert main(["filters", str(REAL), "--json", "--plots", str(tmp_path)]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["figures"] == ["spectrum.png", "spectrogram.png"]
    for name in out["figures"]:
        assert (tmp_path / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert len(out["hover"]["spectrum"]["f_hz"]) == 513


def test_cli_text(capsys):
    assert main(["filters", str(REAL), "--crossover", "8"]) == 0
    text = capsys.readouterr().out
    assert "fixed resonances" in text and "recommended: INS_GYRO_FILTER=" in text
    assert "phase lag at 8 Hz" in text


@pytest.mark.parametrize(
    ("name", "words"),
    [("arducopter_4.3.7_quad_auto.bin", ("INS_LOG_BAT_MASK", "INS_LOG_BAT_OPT", "LOG_BITMASK")),
     ("px4_sitl_events.ulg", ("SDLOG_PROFILE",))],
)  # fmt: skip
def test_log_without_fast_gyro_is_refused_naming_the_parameters(name, words, capsys):
    assert main(["filters", str(DATA / name)]) == 5
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "nothing to analyse" in err
    for w in words:
        assert w in err


def test_slow_px4_log_is_analysed_with_a_warning():
    g = logdata.read(DATA / "px4_cubeorange_vtol.ulg")
    assert g.source == "vehicle_angular_velocity" and g.batches
    assert any("folds back" in w and "SDLOG_PROFILE" in w for w in g.warnings)


def test_bad_options_are_usage_errors(capsys):
    assert main(["filters", str(REAL), "--crossover", "0"]) == 2
    assert main(["filters", str(DATA / "no_such.bin")]) == 5


# --- synthetic motor noise: the answer is known ---------------------------------------

NOTCH = filterset.HarmonicNotch(freq_hz=80.0, bandwidth_hz=40.0, attenuation_db=40.0,
                                harmonics=3, ref=0.25, mode=1)  # fmt: skip
VEHICLE = filterset.FilterSet(ARDUPILOT, FS, 400.0, gyro_lpf_hz=40.0, notches=(NOTCH,))


def _motor_batch(rng, thr, t0, f_ref=80.0, ref=0.25, n=1024):
    """A batch of gyro samples: noise, motor lines at f0 = f_ref sqrt(thr/ref) and 2 f0,
    and a frame mode at 150 Hz that does not move."""
    t = np.arange(n) / FS
    f0 = f_ref * np.sqrt(thr / ref)
    xyz = np.empty((n, 3))
    for ax in range(3):
        ph = rng.uniform(0, 2 * np.pi, 3)
        xyz[:, ax] = (0.3 * np.sin(2 * np.pi * f0 * t + ph[0]) + 0.15 * np.sin(4 * np.pi * f0 * t + ph[1])
                      + 0.05 * np.sin(2 * np.pi * 150.0 * t + ph[2]) + 0.002 * rng.normal(size=n))  # fmt: skip
    return logdata.GyroBatch(t0, FS, xyz, post_filter=False)


def _rbj(centre, a, q):
    w = 2 * np.pi * centre / FS
    al = np.sin(w) / (2 * q)
    return (np.array([1 + al * a * a, -2 * np.cos(w), 1 - al * a * a]) / (1 + al),
            np.array([1 + al, -2 * np.cos(w), 1 - al]) / (1 + al))  # fmt: skip


def _logged_post(b, thr):
    """The post-filter batch an autopilot with VEHICLE's filters logs, written with scipy:
    a Butterworth low-pass and the notches (fixed within the batch: constant throttle)."""
    a, q = digital.notch_a_q(80.0, 40.0, 40.0)
    f0 = 80.0 * max(1.0, np.sqrt(thr / 0.25))
    secs = [signal.butter(2, 40.0, fs=FS)] + [_rbj(n * f0, a, q) for n in (1, 2)]
    y = b.xyz.copy()
    for bb, aa in secs:
        y = signal.lfilter(bb, aa, y, axis=0, zi=signal.lfilter_zi(bb, aa)[:, None] * y[0])[0]
    return logdata.GyroBatch(b.t0, FS, y, post_filter=True)


@pytest.fixture(scope="module")
def synthetic():
    rng = np.random.default_rng(11)
    thr = np.repeat([0.2, 0.25, 0.3, 0.35, 0.4, 0.45], 3)
    pre = [_motor_batch(rng, th, 10.0 * i) for i, th in enumerate(thr)]
    post = [_logged_post(b, th) for b, th in zip(pre, thr, strict=True)]
    t = np.concatenate([[b.t0, b.t1] for b in pre])
    g = logdata.GyroLog(Path("synthetic.bin"), "ArduPilot", "synthetic", pre + post, {},
                        throttle=(t, np.repeat(thr, 2)))  # fmt: skip
    return g, thr


def test_prediction_matches_the_logged_post_filter_spectrum(synthetic):
    g, thr = synthetic
    predicted = spectra.welch(analysis.refilter(g, VEHICLE))
    measured = spectra.welch(g.post())
    pre = spectra.welch(g.pre())
    peaks = spectra.find_peaks(pre)
    assert len(peaks) >= 4
    checks = analysis.compare_at_peaks(predicted, measured, [p.f_hz for p in peaks])
    for c in checks:
        assert abs(c.difference_db) < 1.0, c
    # and the prediction is no copy of the input: the filters took peaks down by 20 dB and more
    assert min(pre.level_db(c.f_hz) - c.predicted_db for c in checks) > 10.0


def test_prediction_tells_other_filters_apart(synthetic):
    g, _ = synthetic
    other = filterset.FilterSet(ARDUPILOT, FS, 400.0, gyro_lpf_hz=40.0)  # no notch
    predicted = spectra.welch(analysis.refilter(g, other))
    measured = spectra.welch(g.post())
    f_motor = 80.0  # the fundamental at throttle 0.2 and 0.25
    assert predicted.level_db(f_motor) - measured.level_db(f_motor) > 15.0


def test_synthetic_harmonics_fixed_mode_and_recommendation(synthetic):
    g, thr = synthetic
    study = spectra.by_throttle(g.pre(), thr, n_bins=6)
    assert study.exponent == pytest.approx(0.5, abs=0.05)
    for b in study.bins:
        assert b.f0_hz == pytest.approx(80.0 * np.sqrt(b.throttle / 0.25), rel=0.02)
    assert any(abs(f - 150.0) < 3.0 for f in study.fixed)
    current = filterset.FilterSet(ARDUPILOT, FS, 400.0, gyro_lpf_hz=20.0)
    pre = analysis.pre_levels(study, current, measured_pre=True)
    floor = float(np.median(spectra.welch(g.pre()).total_db()))
    rec = analysis.recommend(study, current, 0.3, 10.0, pre, floor)
    notch = rec["filters"].notches[0]
    # sqrt-law motors: the throttle notch, referenced to the hover throttle
    assert notch.mode == 1 and notch.ref == pytest.approx(0.3)
    assert notch.freq_hz == pytest.approx(80.0 * np.sqrt(0.3 / 0.25), rel=0.02)
    assert notch.harmonics & 0b11 == 0b11
    for r in rec["peaks"]:
        if r["kind"].startswith("motor harmonic"):
            assert r["recommended_gain_db"] <= -analysis.HARMONIC_TARGET_DB
        if r["kind"] == "fixed resonance":
            assert r["recommended_gain_db"] <= -analysis.RESONANCE_TARGET_DB


def test_phase_lag_of_a_filter_set_is_the_filters_phase():
    fset = filterset.FilterSet(ARDUPILOT, FS, 400.0, gyro_lpf_hz=20.0, dterm_lpf_hz=12.0)
    b, a = signal.butter(2, 20.0, fs=FS)
    lpf = -np.degrees(np.angle(signal.freqz(b, a, worN=[10.0], fs=FS)[1][0]))
    assert filterset.phase_lag_deg(fset, 10.0) == pytest.approx(lpf, abs=1e-6)
    alpha = (1 / 400) / (1 / 400 + 1 / (2 * np.pi * 12.0))
    d = -np.degrees(np.angle(signal.freqz([alpha], [1, alpha - 1], worN=[10.0], fs=400.0)[1][0]))
    assert filterset.phase_lag_deg(fset, 10.0, path="d") == pytest.approx(lpf + d, abs=1e-6)
    # a notch far above the crossover costs little; one near it, much
    far = filterset.FilterSet(ARDUPILOT, FS, 400.0, notches=(NOTCH,))
    near = filterset.FilterSet(
        ARDUPILOT, FS, 400.0, notches=(filterset.HarmonicNotch(15.0, 10.0, 40.0, 1),)
    )
    assert (
        filterset.phase_lag_deg(far, 10.0, 0.25)
        < 8.0
        < 20.0
        < filterset.phase_lag_deg(near, 10.0, 0.25)
    )


# --- ArduCopter SITL with motor vibration: ArduPilot's own filters as the reference -------

SITL = DATA / "arducopter_sitl_vibration_gyr.bin"


@pytest.fixture(scope="module")
def sitl():
    return report.analyse(SITL, crossover_hz=10.0)


def test_sitl_prediction_matches_ardupilots_post_filter_gyro(sitl):
    rep, work = sitl
    assert rep["source"] == "GYR" and rep["batches"] == {"pre_filter": 8, "post_filter": 8}
    assert not any("folds back" in w for w in rep["warnings"])  # logged at the filters' rate
    pred = rep["prediction"]
    assert pred["available"] and len(pred["check"]) >= 2
    for c in pred["check"]:
        assert abs(c["difference_db"]) < 1.0, c
    # the filters did something at the motor peak: the check is no comparison of equals
    motor = max(work["hover_peaks"], key=lambda p: p.level_db)
    assert 125.0 < motor.f_hz < 160.0
    post = next(c for c in pred["check"] if c["f_hz"] == motor.f_hz)
    assert motor.level_db - post["measured_db"] > 20.0


def test_sitl_motor_peak_follows_throttle_and_gets_a_throttle_notch(sitl):
    rep, _ = sitl
    bins = rep["throttle"]["bins"]
    f0 = [b["fundamental_hz"] for b in bins]
    assert f0 == sorted(f0) and f0[-1] - f0[0] > 10.0  # rotor speed rises with throttle
    p = rep["recommended"]["params"]
    assert p["INS_HNTCH_MODE"] == 1 and p["INS_HNTCH_REF"] == pytest.approx(
        0.39, abs=1e-3
    )  # MOT_THST_HOVER
    assert f0[0] * 0.9 < p["INS_HNTCH_FREQ"] < f0[-1] * 1.1
    for r in rep["recommended"]["peaks"]:
        if r["kind"] == "motor harmonic 1":
            assert r["recommended_gain_db"] < r["current_gain_db"] - 10.0


def test_a_gyro_logged_slower_than_the_filters_keeps_its_notch():
    rep, work = report.analyse(DATA / "arducopter_sitl_acro_rollstep.bin")
    assert rep["source"] == "RATE" and rep["sample_rate_hz"] == pytest.approx(400.0, abs=1.0)
    # the filters are modelled at ArduPilot's backend rate, not at the log's
    assert rep["filter_rate_hz"] == 1000.0 * 2 ** int(work["g"].params.get("INS_GYRO_RATE", 0))
    assert any("aliases" in w for w in rep["warnings"])
    assert not any(k.startswith("INS_HNTCH") for k in rep["recommended"]["params"])
    assert rep["recommended"]["notch_choice"] == []


def test_px4_filters_come_from_its_parameters():
    rep, work = report.analyse(DATA / "px4_cubeorange_vtol.ulg")
    params = work["g"].params
    assert rep["autopilot"] == "PX4"
    assert rep["current"]["params"]["IMU_GYRO_CUTOFF"] == params["IMU_GYRO_CUTOFF"]
    assert rep["current"]["params"]["IMU_DGYRO_CUTOFF"] == params["IMU_DGYRO_CUTOFF"]
    # PX4's D-term low-pass is second order at the gyro rate, on the D path only
    cur = work["current"]
    lags = filterset.phase_lags(cur, 10.0, 0.5, "d")
    b, a = signal.butter(2, params["IMU_DGYRO_CUTOFF"], fs=cur.gyro_rate_hz)
    ref = -np.degrees(np.angle(signal.freqz(b, a, worN=[10.0], fs=cur.gyro_rate_hz)[1][0]))
    assert lags["D-term low-pass"] == pytest.approx(ref, abs=1e-6)
    assert "D-term low-pass" not in filterset.phase_lags(cur, 10.0, 0.5, "feedback")


def test_a_logger_that_dropped_the_gyro_is_refused_saying_what_to_set():
    """ArduCopter's SITL at 10x on a loaded machine with raw IMU logging (INS_RAW_LOG_OPT 9,
    LOG_BITMASK bit 19): its logger dropped 19001 messages in these 6 s (DSF.Dp), and GYR
    held one whole batch each of pre- and post-filter. The count is read from the log, the
    warning says what to set, and the joint design refuses the flight with it."""
    from hexagcs.errors import HexaError
    from hexagcs.filters import joint

    rep, work = report.analyse(DATA / "arducopter_sitl_raw_gyr_dropped.bin")
    assert rep["source"] == "GYR" and rep["logger_dropped"] == 19001
    assert rep["batches"] == {"pre_filter": 1, "post_filter": 1}
    (warning,) = [w for w in rep["warnings"] if "dropped" in w]
    assert "19001" in warning and "\n" not in warning
    assert "INS_LOG_BAT_MASK 1" in warning and "INS_LOG_BAT_OPT 4" in warning
    assert "reboot" in warning
    noise = joint.NoiseStudy.from_analysis(work)
    with pytest.raises(
        HexaError, match=r"fewer than 4.*dropped 19001 messages.*INS_LOG_BAT_MASK 1"
    ):
        joint.design(noise, {}, None, {})


def test_the_batch_sampler_keeps_whole_batches_on_a_loaded_logger():
    """The same SITL, speedup and load with the batch sampler (INS_LOG_BAT_MASK 1,
    INS_LOG_BAT_OPT 4, booted with it) and no raw IMU stream: the logger dropped nothing,
    every batch is whole (1024 samples at 1 kHz), pre- and post-filter alternating."""
    g = logdata.read(DATA / "arducopter_sitl_batches_loaded.bin")
    assert g.source == "batch sampler (ISBH/ISBD)" and g.dropped == 0
    assert len(g.pre()) == len(g.post()) == 4
    assert all(len(b.xyz) == 1024 and abs(b.fs - 1000.0) < 0.1 for b in g.batches)
    assert not [w for w in g.warnings if "dropped" in w]
    rep, _ = report.analyse(DATA / "arducopter_sitl_batches_loaded.bin")
    # the motor peak SIM_VIB_MOT_MAX 250 puts at 137 Hz in hover is there
    assert any(abs(p["f_hz"] - 137.7) < 2 for p in rep["hover"]["peaks"])


def test_a_prediction_is_checked_at_the_resolution_the_batch_sampler_logged():
    """The batch sampler writes integers (ISBH.mul per rad/s): its post-filter spectrum
    has a floor near -92 dB that the filtered floats of the prediction lack. Checked as
    logged (rounded the same way), a peak the filters take below that floor is predicted
    at the floor, where the log has it, not 25 dB under it."""
    rep, work = report.analyse(DATA / "arducopter_sitl_batches_loaded.bin")
    assert all(b.lsb > 0 for b in work["g"].batches)
    floats = work["predicted_current"]
    deep = [c for c in rep["prediction"]["check"] if floats.level_db(c["f_hz"]) < -110]
    assert len(deep) >= 2  # the second harmonic's neighbours, 258.8 and 304.7 Hz
    for c in deep:
        assert c["measured_db"] > -96 and abs(c["difference_db"]) <= 3.0


def test_a_take_off_at_the_hover_throttle_is_not_hover():
    """A batch whose mean throttle is the hover's but whose rotors spin at two thirds of
    their hover speed (a take-off's spool-up, a landing) vibrates at a lower fundamental:
    where the log has the rotor speed it is left out of the hover, whose spectrum then
    shows the motors' hover harmonics only; without the rotor speed it stays in."""
    rng = np.random.default_rng(5)
    hover, fs, n = 0.37, 1000.0, 1024
    rotor = [60.0] * 10 + [40.0]  # the last batch: the rotors still spinning up
    batches, t_rot, hz = [], [], []
    for i, f0 in enumerate(rotor):
        t0 = 1.1 * i
        t = np.arange(n) / fs
        xyz = np.column_stack([0.05 * np.sin(2 * np.pi * f0 * t + rng.uniform(0, 6.3))
                               + 0.001 * rng.standard_normal(n) for _ in range(3)])  # fmt: skip
        batches.append(logdata.GyroBatch(t0, fs, xyz, False))
        t_rot += [t0, t0 + 1.0]
        hz += [f0, f0]
    t_thr = np.array([0.0, 1.1 * len(rotor) + 1.0])
    params = {"INS_GYRO_FILTER": 20.0, "SCHED_LOOP_RATE": 400.0, "MOT_THST_HOVER": hover}

    def hover_of(with_rotor: bool):
        g = logdata.GyroLog(Path("spool.bin"), "ArduPilot", "GYR", list(batches), dict(params),
                            throttle=(t_thr, np.full(2, hover)),
                            rotor_hz=(np.array(t_rot), np.array(hz)) if with_rotor else None,
                            model=ARDUPILOT)  # fmt: skip
        _, work = report.analyse_gyro(g)
        return work["hover_batches"], [p.f_hz for p in work["hover_peaks"]]

    kept, peaks = hover_of(True)
    assert [b.t0 for b in kept] == [b.t0 for b in batches[:-1]]
    assert peaks and all(abs(f - 60.0) < 3.0 for f in peaks), peaks
    kept, peaks = hover_of(False)
    assert len(kept) == len(batches)
    assert any(abs(f - 40.0) < 3.0 for f in peaks), peaks
