import json

import numpy as np
import pytest
from scipy import signal

from hexagcs.ident.arx import arx
from hexagcs.ident.d2c import d2c
from hexagcs.ident.errors import IdentError
from hexagcs.ident.modelfile import load_model, save_model, to_summary_dict
from hexagcs.ident.pem import armax, bj, oe
from hexagcs.ident.process import procest

SUMMARY_KEYS = {"axis", "structure", "orders", "Ts", "fit_sim", "fit_pred", "continuous"}


@pytest.fixture(scope="module")
def data():
    rng = np.random.default_rng(0)
    u = rng.standard_normal(2000)
    y = signal.lfilter([0, 0.1, 0.05], [1, -1.5, 0.7], u) + 0.01 * rng.standard_normal(2000)
    return u, y


def _finish(m):
    m.axis, m.fit_sim, m.fit_pred, m.k_pred = "roll", 91.5, 98.25, 5
    if m.continuous is None:
        m.continuous = d2c(m)
    return m


@pytest.mark.parametrize(
    "make, polys",
    [
        (lambda u, y: arx(u, y, 0.02, 2, 2, 1), {"a", "b"}),
        (lambda u, y: armax(u, y, 0.02, 2, 2, 1, 1), {"a", "b", "c"}),
        (lambda u, y: oe(u, y, 0.02, 2, 2, 1), {"b", "f"}),
        (lambda u, y: bj(u, y, 0.02, 2, 1, 1, 2, 1), {"b", "c", "d", "f"}),
        (lambda u, y: procest(u, y, 0.02, "P2"), {"b", "f"}),
    ],
)
def test_summary_dict_has_exactly_the_structure_fields(data, make, polys):
    m = _finish(make(*data))
    s = to_summary_dict(m)
    assert set(s) == SUMMARY_KEYS | polys
    assert set(s["continuous"]) == {"num", "den", "delay"}
    assert s["fit_pred"] == 98.25 and s["axis"] == "roll"
    json.dumps(s)  # plain JSON types only


def test_summary_omits_what_is_missing(data):
    m = arx(*data, 0.02, 2, 2, 1)
    s = to_summary_dict(m)
    assert set(s) == {"axis", "structure", "orders", "Ts", "a", "b"}
    assert s["axis"] is None


def test_round_trip(tmp_path, data):
    m = _finish(armax(*data, 0.02, 2, 2, 1, 1))
    path = save_model(tmp_path / "sub" / "roll.json", m)
    back = load_model(path)
    for name in "abcdf":
        assert np.array_equal(getattr(back, name), getattr(m, name))
    assert np.array_equal(back.covariance, m.covariance)
    assert np.array_equal(back.std, m.std)
    assert back.orders == m.orders and back.Ts == m.Ts and back.name == m.name
    assert back.continuous.num.tolist() == m.continuous.num.tolist()
    assert back.fit_sim == m.fit_sim and back.k_pred == 5
    assert [p.name for p in (tmp_path / "sub").iterdir()] == ["roll.json"]  # no temp file left
    doc = json.loads(path.read_text())
    assert doc["continuous"]["delay"] == m.continuous.delay


def test_file_read_by_tuning_has_continuous_plant(tmp_path, data):
    m = _finish(arx(*data, 0.02, 2, 2, 1))
    doc = json.loads(save_model(tmp_path / "m.json", m).read_text())
    assert doc["axis"] == "roll" and len(doc["continuous"]["den"]) == 3


def test_bad_files(tmp_path):
    with pytest.raises(IdentError, match="cannot read model file"):
        load_model(tmp_path / "missing.json")
    (tmp_path / "x.json").write_text("{not json")
    with pytest.raises(IdentError, match="not JSON"):
        load_model(tmp_path / "x.json")
    (tmp_path / "y.json").write_text('{"format": "something else"}')
    with pytest.raises(IdentError, match="not a hexagcs-ident-model"):
        load_model(tmp_path / "y.json")
    (tmp_path / "z.json").write_text('{"format": "hexagcs-ident-model", "version": 1}')
    with pytest.raises(IdentError, match="malformed"):
        load_model(tmp_path / "z.json")


@pytest.mark.parametrize(
    "make",
    [
        lambda u, y: arx(u, y, 0.02, 2, 2, 1),
        lambda u, y: oe(u, y, 0.02, 2, 2, 1),
        lambda u, y: bj(u, y, 0.02, 2, 1, 1, 2, 1),
        lambda u, y: procest(u, y, 0.02, "P2"),
    ],
)
def test_model_file_carries_the_continuous_uncertainty(tmp_path, data, make):
    from hexagcs.ident.uncertainty import continuous_covariance

    m = _finish(make(*data))
    save_model(tmp_path / "m.json", m)
    doc = json.loads((tmp_path / "m.json").read_text())
    unc = doc["continuous_uncertainty"]
    want = continuous_covariance(m)
    np.testing.assert_allclose(unc["den_std"][1:], want.den_std, rtol=1e-9)
    np.testing.assert_allclose(unc["num_std"], want.num_std, rtol=1e-9)
    assert unc["den_std"][0] == 0.0 and all(s > 0 for s in unc["den_std"][1:])
    # the same numbers come back from the loaded model's covariance
    again = continuous_covariance(load_model(tmp_path / "m.json"))
    np.testing.assert_allclose(again.den_std, want.den_std, rtol=1e-6)
