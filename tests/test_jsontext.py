"""Summaries are JSON that strict parsers read."""

import json
import math

import numpy as np
import pytest

from hexagcs import jsontext


def test_non_finite_numbers_become_null():
    text = jsontext.dumps({"settling_s": math.inf, "fit": [1.0, math.nan], "n": np.int64(3)})
    assert "Infinity" not in text and "NaN" not in text
    assert json.loads(text, parse_constant=pytest.fail) == {
        "settling_s": None,
        "fit": [1.0, None],
        "n": 3,
    }


def test_numpy_arrays_and_scalars_are_plain_numbers():
    assert json.loads(jsontext.dumps({"a": np.array([0.5, np.inf]), "b": np.float32(2.0)})) == {
        "a": [0.5, None],
        "b": 2.0,
    }
