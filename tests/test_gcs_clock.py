"""The vehicle clock the ground station schedules by, between telemetry reports."""

import pytest

from hexagcs.link.telemetry import CLOCK_AHEAD_MIN_MS, VehicleClock


def _reports(clock, speed, interval_ms, n, wall0=0.0, ms0=0):
    """``n`` reports ``interval_ms`` of vehicle time apart from a vehicle at ``speed``."""
    for k in range(n):
        clock.update(ms0 + k * interval_ms, wall=wall0 + k * interval_ms / 1000.0 / speed)
    return wall0 + (n - 1) * interval_ms / 1000.0 / speed, ms0 + (n - 1) * interval_ms


def test_speed_and_report_interval_are_measured():
    c = VehicleClock()
    _reports(c, speed=20.0, interval_ms=20, n=200)
    assert c.speed == pytest.approx(20.0, rel=1e-6)
    assert c.interval_ms == pytest.approx(20.0)


def test_extrapolates_between_reports_at_the_vehicle_speed():
    c = VehicleClock()
    wall, ms = _reports(c, speed=1.0, interval_ms=20, n=100)
    assert c.now_ms(wall + 0.010) == pytest.approx(ms + 10.0)


def test_a_stalled_fast_vehicle_is_not_extrapolated_far():
    # At --speedup max the SITL runs at hundreds of times real time until the CPU starves
    # it; a few wall milliseconds of silence must not read as seconds of flight.
    c = VehicleClock()
    wall, ms = _reports(c, speed=250.0, interval_ms=20, n=2000)
    assert c.now_ms(wall + 0.020) - ms == pytest.approx(CLOCK_AHEAD_MIN_MS)


def test_sparse_reports_still_extrapolate_over_their_interval():
    # A real autopilot streaming ATTITUDE at 4 Hz: the RC streamer times its 50 Hz sends
    # between reports 250 ms apart.
    c = VehicleClock()
    wall, ms = _reports(c, speed=1.0, interval_ms=250, n=10)
    assert c.now_ms(wall + 0.200) == pytest.approx(ms + 200.0)


def test_never_goes_backwards_over_small_corrections():
    c = VehicleClock()
    wall, ms = _reports(c, speed=1.0, interval_ms=20, n=100)
    ahead = c.now_ms(wall + 0.050)
    c.update(int(ms + 10), wall=wall + 0.050)  # the vehicle was slower than extrapolated
    assert c.now_ms(wall + 0.050) == ahead


def test_a_data_stamp_seconds_old_is_no_restart():
    """PX4's ATTITUDE_TARGET in ACRO keeps the time its attitude set-point was last
    written; between ATTITUDE reports of a vehicle at 5x it must leave the clock alone:
    taken for a restart, it had the clock measure hundreds of vehicle seconds per wall
    second and run seconds ahead of the vehicle."""
    c = VehicleClock()
    speed, interval, frozen = 5.0, 40, 10_000
    wall, ms = _reports(c, speed, interval, n=50, ms0=frozen + 100)
    for k in range(1, 200):
        ms += interval
        wall += interval / 1000.0 / speed
        c.update(ms, wall=wall)
        c.update(frozen, wall=wall + 0.0002, now=False)  # stamped when ACRO began
        assert c.speed == pytest.approx(speed, rel=0.02), k
        assert c.now_ms(wall + 0.004) == pytest.approx(ms + 20.0), k
    # A stamp of the sending seconds back is still a vehicle that restarted.
    c.update(500, wall=wall + 0.01)
    assert c.last_ms == 500
