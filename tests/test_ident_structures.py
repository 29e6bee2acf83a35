"""The structure registry: a structure added in one place is usable from the command line."""

import json

import numpy as np
import pytest

from hexagcs.cli import main
from hexagcs.ident import structures
from hexagcs.ident.arx import arx
from hexagcs.ident.synthetic import exp_chirp, plant_data

TS = 1 / 60


@pytest.fixture
def fir():
    """A finite impulse response y = B·u: an ARX without poles, candidates from ARX's nb, nk."""
    st = structures.register(structures.Structure(
        "fir", ("nb", "nk"), ("b",),
        lambda u, y, ts, o, ax: arx(u, y, ts, 0, o["nb"], o["nk"], axis=ax),
        candidates=lambda a: [{"nb": n, "nk": a["nk"]} for n in (20, 40)],
        uses_arx_orders=True,
    ))  # fmt: skip
    yield st
    structures.unregister("fir")


def test_a_registered_structure_is_usable_from_the_command_line(tmp_path, capsys, fir):
    # a plant fast enough that 40 taps hold its impulse response; unfiltered, because the
    # lagged inputs of a low-passed record are nearly collinear
    d = plant_data(exp_chirp(0.1, 5, 40, 60, seed=0), TS, num=[400.0], den=[1.0, 40.0, 400.0],
                   noise_std=0.001, seed=1)  # fmt: skip
    path = tmp_path / "d.csv"
    np.savetxt(path, np.column_stack([d.t, d.u, d.y]), delimiter=",", header="t,u,y", comments="")
    raw = ["--cutoff", "0"]
    assert (
        main(["--json", "ident", str(path), *raw, "--structure", "fir", "--orders", "40", "1"]) == 0
    )
    (m,) = json.loads(capsys.readouterr().out)["models"]
    assert m["structure"] == "fir" and m["orders"] == {"na": 0, "nb": 40, "nk": 1}
    assert set(m) & set("abcdf") == {"b"} and len(m["b"]) == 41
    assert m["fit_sim"] > 95
    # without orders its own search runs, from the ARX orders
    assert main(["ident", str(path), *raw, "--structure", "fir"]) == 0
    out = capsys.readouterr().out
    assert "fir(20,1)" in out or "fir(40,1)" in out
    assert main(["ident", str(path), "--structure", "fir", "--orders", "40"]) == 2
    assert "--orders for fir takes NB NK" in capsys.readouterr().err


def test_unknown_structures_and_the_defaults():
    assert structures.default_names() == (
        "arx", "armax", "oe", "process", "fd", "indirect", "twostage"
    )  # fmt: skip
    # the closed-loop ones only for records with the excitation (and the loop)
    assert structures.get("indirect").needs == ("r", "loop")
    assert "bj" in structures.names()
    with pytest.raises(Exception, match="unknown model structure 'narx'"):
        structures.get("narx")
    assert structures.get("oe").candidates({"na": 2, "nb": 2, "nk": 1}) == [
        {"nb": 2, "nf": 2, "nk": 1}
    ]
    assert structures.get("bj").parse_orders([2, 1, 1, 2, 1]) == {
        "nb": 2, "nc": 1, "nd": 1, "nf": 2, "nk": 1,
    }  # fmt: skip
