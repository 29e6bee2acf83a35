"""``hexagcs filters`` asks each autopilot's profile for its filter chain and its log's gyro.

The figures of ``hexagcs filters LOG --json`` on an ArduCopter and a PX4 log were recorded
with the filters package as it was when it modelled ArduPilot's and PX4's filters itself;
the report made through the profiles' filter models must give the same figures.
"""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from scipy import signal

from hexagcs.autopilots import Generic, HexaSitl, log_profile
from hexagcs.autopilots.filtermodel import FilterModel
from hexagcs.cli import main
from hexagcs.errors import UnsupportedError
from hexagcs.filters import filterset

DATA = Path(__file__).parent / "data"

#: Recorded before the filter chains moved into the profiles (rounded as written).
RECORDED = {
    "arducopter_4.3.7_quad_gyro_batches.bin": {
        "autopilot": "ArduPilot", "source": "batch sampler (ISBH/ISBD)",
        "filter_rate_hz": 2004.092, "batches": {"pre_filter": 0, "post_filter": 71},
        "hover": (0.14851, "MOT_THST_HOVER"),
        "current": {"INS_GYRO_FILTER": 20.0, "ATC_RAT_RLL_FLTE": 0.0, "ATC_RAT_RLL_FLTD": 12.0,
                    "INS_HNTCH_ENABLE": 1, "INS_HNTCH_MODE": 1, "INS_HNTCH_FREQ": 110.0,
                    "INS_HNTCH_BW": 40.0, "INS_HNTCH_ATT": 40.0, "INS_HNTCH_HMNCS": 3,
                    "INS_HNTCH_REF": 0.21331170201301575, "INS_HNTCH_FM_RAT": 1.0,
                    "INS_HNTCH_OPTS": 0},
        "recommended": {"INS_GYRO_FILTER": 40.0, "ATC_RAT_RLL_FLTE": 0.0,
                        "ATC_RAT_RLL_FLTD": 20.0, "INS_HNTCH_ENABLE": 1, "INS_HNTCH_MODE": 0,
                        "INS_HNTCH_FREQ": 59.3, "INS_HNTCH_BW": 59.3, "INS_HNTCH_ATT": 40.0,
                        "INS_HNTCH_HMNCS": 7, "INS_HNTCH_REF": 0.0, "INS_HNTCH_FM_RAT": 1.0,
                        "INS_HNTCH_OPTS": 0},
        "lag": {"current": {"feedback": {"gyro low-pass": 43.302, "notch": 3.081, "error filter": 0.0},
                            "d": {"gyro low-pass": 43.302, "notch": 3.081, "error filter": 0.0,
                                  "D-term low-pass": 37.92}},
                "recommended": {"feedback": {"gyro low-pass": 20.636, "notch": 26.169, "error filter": 0.0},
                                "d": {"gyro low-pass": 20.636, "notch": 26.169, "error filter": 0.0,
                                      "D-term low-pass": 25.602}}},
        "totals": {"current": (46.383, 84.303), "recommended": (46.805, 72.407)},
        "gains": [(97.86, -33.78, -36.09), (170.27, -40.23, -57.8), (56.76, -18.6, -35.24),
                  (95.9, -32.43, -35.01), (178.1, -41.58, -73.42), (56.76, -18.6, -35.24),
                  (97.86, -33.78, -36.09), (185.93, -43.25, -57.55), (58.71, -19.22, -47.09),
                  (119.38, -40.48, -65.69), (195.71, -45.82, -51.09), (58.71, -19.17, -47.09),
                  (123.3, -41.93, -54.56), (201.58, -45.81, -48.92), (60.67, -19.69, -42.16),
                  (125.26, -44.33, -52.18), (183.97, -41.41, -59.84)],
        "notch_choice": [(1, 14.7, 0.91, 4.76), (0, 14.8, 8.9, 4.73), (1, 29.5, 3.39, 10.39),
                         (0, 29.7, 17.09, 10.32), (1, 44.2, 6.76, 17.28), (0, 44.5, 22.65, 17.16),
                         (1, 58.9, 10.91, 26.35), (0, 59.3, 28.19, 26.17)],
        "check": [],
        "warnings": [],
        "why": "the log has no pre-filter batches (INS_LOG_BAT_OPT 4 logs both)",
    },
    "arducopter_sitl_vibration_gyr.bin": {
        "autopilot": "ArduPilot", "source": "GYR",
        "filter_rate_hz": 1000.074, "batches": {"pre_filter": 8, "post_filter": 8},
        "hover": (0.39, "MOT_THST_HOVER"),
        "current": {"INS_GYRO_FILTER": 40.0, "ATC_RAT_RLL_FLTE": 0.0, "ATC_RAT_RLL_FLTD": 20.0,
                    "INS_HNTCH_ENABLE": 1, "INS_HNTCH_MODE": 1, "INS_HNTCH_FREQ": 80.0,
                    "INS_HNTCH_BW": 40.0, "INS_HNTCH_ATT": 40.0, "INS_HNTCH_HMNCS": 3,
                    "INS_HNTCH_REF": 0.3499999940395355, "INS_HNTCH_FM_RAT": 1.0,
                    "INS_HNTCH_OPTS": 0},
        "recommended": {"INS_GYRO_FILTER": 30.0, "ATC_RAT_RLL_FLTE": 0.0,
                        "ATC_RAT_RLL_FLTD": 15.0, "INS_HNTCH_ENABLE": 1, "INS_HNTCH_MODE": 1,
                        "INS_HNTCH_FREQ": 145.1, "INS_HNTCH_BW": 145.1, "INS_HNTCH_ATT": 40.0,
                        "INS_HNTCH_HMNCS": 1, "INS_HNTCH_REF": 0.39, "INS_HNTCH_FM_RAT": 0.92,
                        "INS_HNTCH_OPTS": 0},
        "lag": {"current": {"feedback": {"gyro low-pass": 20.557, "notch": 5.65, "error filter": 0.0},
                            "d": {"gyro low-pass": 20.557, "notch": 5.65, "error filter": 0.0,
                                  "D-term low-pass": 25.602}},
                "recommended": {"feedback": {"gyro low-pass": 27.86, "notch": 5.459, "error filter": 0.0},
                                "d": {"gyro low-pass": 27.86, "notch": 5.459, "error filter": 0.0,
                                      "D-term low-pass": 32.25}}},
        "totals": {"current": (26.206, 51.809), "recommended": (33.319, 65.57)},
        "gains": [(31.25, -1.7, -3.85), (108.41, -22.03, -32.51), (121.1, -24.12, -39.67),
                  (133.8, -27.63, -54.6), (153.33, -40.43, -45.26), (158.21, -51.66, -43.75),
                  (165.05, -44.87, -42.4), (170.91, -39.05, -41.69), (35.16, -2.47, -5.19),
                  (110.36, -22.32, -32.88), (116.22, -23.13, -35.8), (119.15, -23.63, -37.45),
                  (136.73, -28.22, -56.73), (159.19, -47.14, -44.45), (164.07, -53.69, -43.31),
                  (167.0, -45.84, -42.8), (20.51, -0.4, -1.03), (31.25, -1.67, -3.8),
                  (110.36, -22.54, -31.93), (140.64, -28.68, -56.5), (150.4, -32.97, -52.3),
                  (165.05, -50.14, -44.68), (173.84, -43.64, -43.08), (182.63, -37.9, -42.23),
                  (29.29, -1.32, -3.14), (113.24, -23.11, -32.03), (129.84, -25.26, -40.0),
                  (153.27, -32.18, -56.41), (184.51, -40.93, -43.33), (192.32, -37.73, -42.79),
                  (196.22, -36.86, -42.64), (208.91, -35.61, -42.49)],
        "notch_choice": [(1, 36.3, 13.03, 0.98), (0, 35.9, 5.82, 0.99), (1, 72.6, 19.58, 2.13),
                         (0, 71.8, 11.57, 2.16), (1, 108.8, 23.94, 3.55), (0, 107.7, 15.83, 3.6),
                         (1, 145.1, 27.53, 5.46), (0, 143.5, 19.47, 5.53)],
        "check": [(29.3, 0.0), (133.79, 0.107), (153.32, 0.062)],
        "warnings": [],
        "why": None,
    },
    "px4_cubeorange_vtol.ulg": {
        "autopilot": "PX4", "source": "vehicle_angular_velocity",
        "filter_rate_hz": 1000.0, "batches": {"pre_filter": 0, "post_filter": 1},
        "hover": (0.0421, "median throttle in flight"),
        "current": {"IMU_GYRO_CUTOFF": 40.0, "IMU_DGYRO_CUTOFF": 15.0},
        "recommended": {"IMU_GYRO_CUTOFF": 80.0, "IMU_DGYRO_CUTOFF": 40.0},
        "lag": {"current": {"feedback": {"gyro low-pass": 20.557, "notch": 0.0},
                            "d": {"gyro low-pass": 20.557, "notch": 0.0, "D-term low-pass": 59.464}},
                "recommended": {"feedback": {"gyro low-pass": 9.967, "notch": 0.0},
                                "d": {"gyro low-pass": 9.967, "notch": 0.0, "D-term low-pass": 20.557}}},
        "totals": {"current": (20.557, 80.021), "recommended": (9.967, 30.523)},
        "gains": [(22.04, -0.38, -0.02), (22.88, -0.44, -0.03), (24.0, -0.52, -0.03),
                  (27.9, -0.91, -0.06), (30.69, -1.28, -0.09), (33.48, -1.73, -0.12),
                  (37.39, -2.46, -0.19), (45.76, -4.35, -0.42)],
        "notch_choice": [],
        "check": [],
        "warnings": [
            "the gyro is logged at 286 Hz (vehicle_angular_velocity): noise above 143 Hz folds "
            "back into the spectrum: log the gyro at its sensor rate: set SDLOG_PROFILE bit 3 "
            "(high rate) or bit 4 (debug), or bit 7 (raw FIFO: sensor_gyro_fifo) and fly again",
            "the gyro filters are modelled at 1 kHz (the sensor rate is not logged)",
            "vehicle_angular_velocity is logged slower than the filters run: its peaks may be "
            "aliases, so the notch is left as it is",
        ],
        # before: ArduPilot's INS_LOG_BAT_OPT hint on a PX4 log; now PX4's own
        "why": "the log has no pre-filter gyro (sensor_gyro)",
    },
}  # fmt: skip


def _close(got: list, want: list, atol: float) -> bool:
    """The same rows, each figure within ``atol`` of the recorded (rounded) one."""
    return len(got) == len(want) and (not got or np.allclose(got, want, atol=atol))


def _report(name: str, capsys) -> dict:
    assert main(["filters", str(DATA / name), "--json"]) == 0
    return json.loads(capsys.readouterr().out)


@pytest.mark.parametrize("name", sorted(RECORDED))
def test_filters_gives_the_figures_recorded_before_the_chains_moved(name, capsys):
    want, r = RECORDED[name], _report(name, capsys)
    assert (r["autopilot"], r["source"], r["batches"]) == (
        want["autopilot"], want["source"], want["batches"])  # fmt: skip
    assert r["filter_rate_hz"] == pytest.approx(want["filter_rate_hz"], abs=1e-3)
    assert (round(r["hover"]["throttle"], 5), r["hover"]["from"]) == pytest.approx(want["hover"])
    assert r["current"]["params"] == pytest.approx(want["current"])
    assert r["recommended"]["params"] == pytest.approx(want["recommended"])
    # the same keys in the same order: the text report prints them so
    assert list(r["recommended"]["params"]) == list(want["recommended"])
    for which, paths in want["lag"].items():
        for path, by_filter in paths.items():
            got = r["phase_lag_deg"][which][path]
            assert got["by_filter"] == pytest.approx(by_filter, abs=1e-3)
        totals = (got := r["phase_lag_deg"][which])["feedback"]["total"], got["d"]["total"]
        assert totals == pytest.approx(want["totals"][which], abs=1e-3)
    gains = [(p["f_hz"], p["current_gain_db"], p["recommended_gain_db"])
             for p in r["recommended"]["peaks"]]  # fmt: skip
    assert _close(gains, want["gains"], 0.006)
    choice = [(c["params"]["INS_HNTCH_MODE"], c["params"]["INS_HNTCH_BW"],
               c["worst_attenuation_db"], c["phase_lag_deg"])
              for c in r["recommended"]["notch_choice"]]  # fmt: skip
    assert _close(choice, want["notch_choice"], 0.006)
    check = [(c["f_hz"], c["difference_db"]) for c in (r["prediction"].get("check") or [])]
    assert len(check) == len(want["check"])
    for (f, diff), (f_want, diff_want) in zip(check, want["check"], strict=True):
        assert (f, diff) == (pytest.approx(f_want, abs=0.006), pytest.approx(diff_want, abs=6e-4))
    assert r["warnings"] == want["warnings"]
    assert r["prediction"].get("why") == want["why"]


def test_each_log_kind_is_read_by_its_profiles_filter_model():
    ardupilot = log_profile("dataflash").filter_model()
    px4 = log_profile("ulog").filter_model()
    assert isinstance(ardupilot, FilterModel) and isinstance(px4, FilterModel)
    # ArduCopter: AC_PID's error filter and a first-order D-term filter at the loop rate
    assert ardupilot.error_filter and not ardupilot.dterm_at_gyro_rate
    # PX4: no error filter; the D-term low-pass on the angular acceleration at the gyro rate
    assert not px4.error_filter and px4.dterm_at_gyro_rate
    # defaults, with the notes that say so, where the log lacks a parameter
    fs = ardupilot.from_params({}, 2000.0, "pitch")
    assert (fs.gyro_lpf_hz, fs.loop_rate_hz, fs.dterm_lpf_hz) == (20.0, 400.0, 20.0)
    assert any("ATC_RAT_PIT_FLTD not in the log" in n for n in fs.notes)
    fs = px4.from_params({"IMU_GYRO_NF0_FRQ": 75.0}, 1000.0, "roll")
    assert (fs.gyro_lpf_hz, fs.dterm_lpf_hz, fs.static_notches) == (40.0, 30.0, ((75.0, 20.0),))
    assert len(fs.notes) == 2
    assert fs.params()["IMU_GYRO_NF0_FRQ"] == 75.0


def test_a_profile_without_a_filter_model_is_refused():
    with pytest.raises(UnsupportedError, match="its gyro filters"):
        Generic().filter_model()


def test_hexa_sitl_filter_model_is_its_own():
    """hexa-sitl's gyro low-pass is first order unless INS_GYRO_FLT_ORD says 2, it has no
    FLTE or FLTD, and its parameters are only the low-pass and the notch it has."""
    model = HexaSitl().filter_model()
    fs = model.from_params({"INS_GYRO_FILTER": 30.0, "SCHED_LOOP_HZ": 60.0}, 540.0, "roll")
    assert (fs.gyro_lpf_order, fs.loop_rate_hz, fs.error_lpf_hz, fs.dterm_lpf_hz) == (
        1,
        60.0,
        0.0,
        0.0,
    )
    assert fs.params() == {"INS_GYRO_FILTER": 30.0}
    assert model.from_params({"INS_GYRO_FLT_ORD": 2}, 540.0, "roll").gyro_lpf_order == 2
    # a first-order low-pass: 45 degrees of lag at its cutoff (well below the IMU rate)
    lag = filterset.phase_lags(replace(fs, gyro_rate_hz=20000.0), 30.0, 0.0)["gyro low-pass"]
    assert lag == pytest.approx(45.0, abs=1.0)


class _LoopRateDterm(FilterModel):
    """A filter chain no autopilot of hexagcs has: no error filter, the D-term low-pass
    first order at the loop rate. Only its flags matter here."""

    name = "test chain"
    error_filter = False
    dterm_at_gyro_rate = False

    def read_gyro(self, path):
        raise NotImplementedError

    def from_params(self, params, gyro_rate_hz, axis):
        raise NotImplementedError

    def params(self, fset):
        return {"lpf": fset.gyro_lpf_hz}

    def notch_params(self, notch):
        return {}

    def with_notch(self, fset, notch):
        return fset

    def filter_rate(self, params, source, fs_log):
        return fs_log

    def fast_data_warning(self, found):
        return found


def test_the_filter_maths_follows_the_models_chain_not_its_name():
    fs, fl = 1000.0, 250.0
    fset = filterset.FilterSet(_LoopRateDterm(), fs, fl, gyro_lpf_hz=50.0, dterm_lpf_hz=25.0)
    lags = filterset.phase_lags(fset, 10.0, 0.0, "d")
    assert set(lags) == {"gyro low-pass", "notch", "D-term low-pass"}
    alpha = (1 / fl) / (1 / fl + 1 / (2 * np.pi * 25.0))
    d = -np.degrees(np.angle(signal.freqz([alpha], [1, alpha - 1], worN=[10.0], fs=fl)[1][0]))
    assert lags["D-term low-pass"] == pytest.approx(d, abs=1e-9)
    assert fset.params() == {"lpf": 50.0} and fset.autopilot == "test chain"
