import json

import numpy as np
import pytest

from hexagcs.cli import main
from hexagcs.ident.synthetic import exp_chirp, plant_data

TS = 1 / 60


@pytest.fixture(scope="module")
def record():
    return plant_data(exp_chirp(0.1, 5, 60, 60, seed=0), TS, noise_std=0.002, seed=1)


def write_csv(path, d, t=None, y=None):
    t = d.t if t is None else t
    y = d.y if y is None else y
    np.savetxt(path, np.column_stack([t, d.u, y]), delimiter=",", header="t,u,y", comments="")
    return path


def run_json(capsys, *argv):
    code = main(["--json", "ident", *map(str, argv)])
    out = capsys.readouterr().out
    assert code == 0
    return json.loads(out)


def test_csv_with_given_structure(tmp_path, capsys, record):
    path = write_csv(tmp_path / "roll.csv", record)
    doc = run_json(capsys, path, "--structure", "arx", "--orders", 2, 2, 1, "--detrend", "none")
    (m,) = doc["models"]
    assert m["structure"] == "arx" and m["orders"] == {"na": 2, "nb": 2, "nk": 1}
    assert len(m["a"]) == 3 and m["b"][0] == 0.0 and "f" not in m
    assert m["continuous"]["den"] == pytest.approx([1, 4.303, 0.6024], rel=0.02)
    assert m["fit_sim"] > 95


def test_json_flag_after_the_command(tmp_path, capsys, record):
    path = write_csv(tmp_path / "roll.csv", record)
    code = main(["ident", str(path), "--structure", "oe", "--orders", "2", "2", "1", "--json"])
    assert code == 0
    (m,) = json.loads(capsys.readouterr().out)["models"]
    assert m["structure"] == "oe" and set(m) >= {"b", "f"} and "a" not in m


def test_npz_with_validation_file_and_report(tmp_path, capsys, record):
    est = tmp_path / "est.npz"
    np.savez(est, t=record.t, u=record.u, y=record.y)
    val_d = plant_data(exp_chirp(0.1, 5, 30, 60, seed=4), TS, noise_std=0.002, seed=5)
    val = write_csv(tmp_path / "val.csv", val_d)
    out = tmp_path / "report"
    doc = run_json(capsys, est, "--validate", val, "--structure", "process", "--orders", "P2",
                   "--axis", "pitch", "--detrend", "none", "--out", out)  # fmt: skip
    (m,) = doc["models"]
    assert m["axis"] == "pitch" and m["orders"]["type"] == "P2"
    assert (out / "report.md").exists() and (out / "bode_pitch.png").exists()
    saved = json.loads((out / "models" / "pitch_process.json").read_text())
    assert saved["continuous"]["den"] == pytest.approx(m["continuous"]["den"])


def test_campaign_directory(tmp_path, capsys, record):
    sets = tmp_path / "datasets"
    sets.mkdir()
    for name, d in (("roll_est", record), ("roll_val", record)):
        np.savez(sets / f"{name}.npz", t=d.t, u=d.u, y=d.y)
    truth = {"roll": {"num": [8.649], "den": [1, 4.303, 0.6024], "delay": 0.0}}
    (tmp_path / "manifest.json").write_text(json.dumps({"truth": truth}))
    doc = run_json(capsys, tmp_path, "--structure", "oe", "--orders", 2, 2, 1, "--detrend", "none")
    assert [m["axis"] for m in doc["models"]] == ["roll"]
    code = main(["ident", str(tmp_path), "--structure", "oe", "--orders", "2", "2", "1"])
    text = capsys.readouterr().out
    assert code == 0 and "vs truth" in text and "oe(2,2,1)" in text


def test_text_output_lists_all_default_structures(tmp_path, capsys, record):
    path = write_csv(tmp_path / "d.csv", record)
    assert main(["ident", str(path), "--detrend", "none"]) == 0
    text = capsys.readouterr().out
    for name in ("arx(", "armax(", "oe(", "process("):
        assert name in text


@pytest.mark.parametrize(
    "argv, code, message",
    [
        (["--structure", "arx", "--orders", "2", "2"], 2, "takes NA NB NK"),
        (["--orders", "2", "2", "1"], 2, "needs a single --structure"),
        (["--structure", "arx", "--orders", "2", "x", "1"], 2, "non-negative integers"),
    ],
)
def test_usage_errors(tmp_path, capsys, record, argv, code, message):
    path = write_csv(tmp_path / "d.csv", record)
    assert main(["ident", str(path), *argv]) == code
    assert message in capsys.readouterr().err


def test_file_errors_exit_5(tmp_path, capsys, record):
    y = record.y.copy()
    y[10] = np.nan
    bad = write_csv(tmp_path / "nan.csv", record, y=y)
    assert main(["ident", str(bad)]) == 5
    assert "NaN" in capsys.readouterr().err
    assert main(["ident", str(tmp_path / "none.csv")]) == 5
    assert "no such file" in capsys.readouterr().err
    fast = plant_data(exp_chirp(0.1, 5, 30, 100, seed=1), 0.01)
    val = write_csv(tmp_path / "fast.csv", fast)
    good = write_csv(tmp_path / "good.csv", record)
    assert main(["ident", str(good), "--validate", str(val)]) == 5
    assert "mismatched sample rates" in capsys.readouterr().err
    short = tmp_path / "short.npz"
    np.savez(short, t=record.t[:20], u=record.u[:20], y=record.y[:20])
    assert main(["ident", str(short)]) == 5
    assert "too little data" in capsys.readouterr().err
    (tmp_path / "cols.csv").write_text("time,u,y\n0,1,2\n")
    assert main(["ident", str(tmp_path / "cols.csv")]) == 5
    assert "header lacks t" in capsys.readouterr().err
    assert main(["ident", str(tmp_path)]) == 5  # a directory without datasets/
    assert "not a campaign directory" in capsys.readouterr().err
    text = tmp_path / "text.npz"
    np.savez(text, t=record.t, u=record.u.astype(str), y=record.y)
    assert main(["ident", str(text)]) == 5
    err = capsys.readouterr().err
    assert "column u is not numeric" in err and len(err.strip().splitlines()) == 1


def test_reads_the_datasets_campaigns_write(tmp_path, capsys, record):
    from hexagcs.campaigns.datasets import write_dataset

    sets = tmp_path / "datasets"
    sets.mkdir()
    extra = {k: np.zeros(record.N) for k in ("angle", "ref", "exc", "y_true")}
    data = {"t": record.t, "u": record.u, "y": record.y, **extra, "recorded": np.ones(record.N)}
    write_dataset(sets / "roll_est", data, {"axis": "roll", "rate_hz": 60.0})
    doc = run_json(capsys, tmp_path, "--structure", "arx", "--orders", 2, 2, 1, "--detrend", "none")
    assert doc["models"][0]["axis"] == "roll"
    doc = run_json(capsys, sets / "roll_est.csv", "--structure", "arx", "--orders", 2, 2, 1)
    assert doc["models"][0]["orders"] == {"na": 2, "nb": 2, "nk": 1}
