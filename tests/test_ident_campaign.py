"""Identification of the rate dynamics on simulator data: integrating process models and
the truth they are scored against (thesis chapter 5)."""

import numpy as np
import pytest
from scipy import signal

from hexagcs.autopilots.hexa_sitl import HEXA_SITL_SIGNALS
from hexagcs.campaigns.datasets import Window, write_datasets
from hexagcs.campaigns.mission import parse_mission
from hexagcs.ident import IdData, identify
from hexagcs.ident.d2c import c2d_zoh
from hexagcs.ident.datafiles import read_npz
from hexagcs.ident.model import ContinuousModel
from hexagcs.ident.preprocess import auto_detrend
from hexagcs.ident.process import ProcessType, procest
from sitl.headless import Scenario, run_scenario
from sitl.model.linearize import truth_summary

# A noise-free roll chirp over the band the truth is scored in; 2° keeps the virtual
# control well inside its linear range (larger steps and chirps drive it to ±100 %).
MISSION = """
[mission]
name = "truth"
rate_hz = 60
[[manoeuvre]]
name = "roll_chirp"
axis = "roll"
input = "angle"
signal = "chirp"
amplitude = 2
f_start_hz = 0.3
f_stop_hz = 4.0
duration_s = 20
use = "estimation"
"""


def test_integrating_process_model_recovers_parameters():
    ts = 1 / 60
    k, tp, td = 0.33, 0.23, 0.0135  # the roll rate plant: motor lag, gyro filter and delay
    rng = np.random.default_rng(4)
    u = signal.lfilter([0.2], [1, -0.8], rng.standard_normal(1200))
    b, f = c2d_zoh([k], [tp, 1.0, 0.0], td, ts)
    y = signal.lfilter(b, f, u) + 1e-4 * rng.standard_normal(u.size)
    m = procest(u, y, ts, "P1DI")
    assert m.param_names == ["K", "Tp1", "Td"]
    assert m.params == pytest.approx([k, tp, td], rel=0.01)
    assert m.continuous.den[-1] == 0.0  # the integrator
    assert ProcessType.parse("p2diz") == ProcessType(2, True, True, True)
    assert ProcessType.parse("P2DIZ").name == "P2DIZ"


def test_auto_detrend_leaves_trimmed_records_alone():
    t = np.arange(100) / 60
    d = IdData(t=t, u=np.sin(t), y=np.cos(t))
    assert auto_detrend(d, "auto") == "constant"
    assert auto_detrend(IdData(t=t, u=d.u, y=d.y, at_trim=True), "auto") is None
    assert auto_detrend(d, None) is None


def test_truth_within_1db_5deg_on_noise_free_sitl_data(tmp_path):
    mission = parse_mission(MISSION, tmp_path / "truth.toml")
    man = mission.manoeuvres[0]
    t0 = 1.0

    def exc(t):
        from hexagcs.campaigns.manoeuvres import signal as man_signal
        from hexagcs.campaigns.manoeuvres import to_si

        on = (t >= t0) & (t < t0 + man.length_s)
        v = np.zeros(t.size)
        v[on] = to_si(man, man_signal(man, t[on] - t0, np.random.default_rng(0)))
        return v, np.where(on, man.sid_axis, 0)

    log = tmp_path / "truth.bin"
    res = run_scenario(
        Scenario(duration=t0 + man.length_s + 1.0, start_altitude=5, excitation=exc,
                 log_path=log, params={"SIM_SENS_NOISE": 0}, seed=1)
    )  # fmt: skip
    window = Window(man, int((t0 - 0.5) * 1e6), int((t0 + man.length_s + 0.5) * 1e6))
    write_datasets(log, [window], mission, tmp_path / "datasets", 100.0, HEXA_SITL_SIGNALS)
    data = read_npz(tmp_path / "datasets" / "roll_est.npz", "roll")
    tr = truth_summary(res.params)["roll"]
    truth = ContinuousModel(num=tr["num"], den=tr["den"], delay=tr["delay"])
    data = IdData(t=data.t, u=data.u, y=data.y, axis="roll", at_trim=True)
    r = identify(data, "process", "P2DIZ", truth=truth, band_hz=(0.3, 4.0))
    tc = r.truth[r.models[0].name]
    assert tc.mag_max_db < 1.0 and tc.phase_max_deg < 5.0, (tc.mag_max_db, tc.phase_max_deg)
