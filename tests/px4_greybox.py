"""The recorded PX4 SITL campaign the grey-box tests fit and design on
(``data/px4_sitl_greybox.npz``: per axis its estimation and validation records and the
model identification chose, with the campaign's hold rate)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from hexagcs.ident.preprocess import IdData

DATA = Path(__file__).parent / "data" / "px4_sitl_greybox.npz"


def load_greybox():
    """The recording's arrays and its metadata."""
    z = np.load(DATA)
    return z, json.loads(str(z["meta"]))


def greybox_record(z, meta, axis: str, part: str) -> IdData:
    """One axis's ``part`` (``"est"`` or ``"val"``) record as identification reads it."""
    g = {k: z[f"{axis}_{part}_{k}"].astype(float) for k in ("t", "u", "y", "ref")}
    hold = 1.0 / meta["axes"][axis]["hold_hz"]
    return IdData(t=g["t"], u=g["u"], y=g["y"], ref=g["ref"], axis=axis, hold_ts=hold,
                  at_trim=True)  # fmt: skip
