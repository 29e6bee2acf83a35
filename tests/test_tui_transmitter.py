"""The virtual transmitter: nudges, spring-back after the last repeat, throttle holds."""

from __future__ import annotations

import pytest

from hexagcs.tui.transmitter import (
    HOLD_S,
    MAX_DEFLECTION,
    RETURN_S,
    STEP,
    THROTTLE_STEP,
    Transmitter,
)


class Clock:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


def test_presses_deflect_and_saturate():
    clock = Clock()
    tx = Transmitter(clock)
    tx.nudge("roll", 1)
    assert tx.update()[0] == pytest.approx(STEP)
    for _ in range(10):
        tx.nudge("roll", 1)
    assert tx.update()[0] == pytest.approx(MAX_DEFLECTION)
    tx.nudge("pitch", -1)
    assert tx.update()[1] == pytest.approx(-STEP)


def test_spring_back_about_a_third_of_a_second_after_the_last_repeat():
    clock = Clock()
    tx = Transmitter(clock)
    for i in range(4):
        clock.t += 0.03  # auto-repeat every 30 ms keeps the stick out
        tx.nudge("yaw", 1)
        assert tx.update()[2] == pytest.approx(min((i + 1) * STEP, MAX_DEFLECTION))
    held = tx.update()[2]
    clock.t += HOLD_S * 0.9
    assert tx.update()[2] == pytest.approx(held)  # the hold bridges the repeat delay
    clock.t += HOLD_S * 0.1 + RETURN_S / 2
    assert 0 < tx.update()[2] < held
    clock.t += RETURN_S
    assert tx.update()[2] == 0.0
    assert tx.centred


def test_reversal_starts_from_centre():
    clock = Clock()
    tx = Transmitter(clock)
    tx.nudge("roll", 1)
    tx.nudge("roll", 1)
    tx.nudge("roll", -1)
    assert tx.update()[0] == pytest.approx(-STEP)


def test_throttle_holds_and_clips():
    clock = Clock()
    tx = Transmitter(clock)
    for _ in range(3):
        tx.throttle_step(1)
    clock.t += 10.0
    assert tx.update()[3] == pytest.approx(3 * THROTTLE_STEP)
    tx.set_throttle(0.99)
    tx.throttle_step(1)
    assert tx.throttle == 1.0
    tx.set_throttle(0.0)
    tx.throttle_step(-1)
    assert tx.throttle == 0.0


def test_centre_keeps_or_sets_throttle():
    tx = Transmitter(Clock())
    tx.set_throttle(0.7)
    tx.nudge("roll", 1)
    tx.centre()
    assert tx.sticks() == (0.0, 0.0, 0.0, 0.7)
    tx.centre(throttle=0.5)
    assert tx.sticks()[3] == 0.5
