"""Waiting in the vehicle's own time: a slow vehicle is waited for, a silent one is not.

The wall clock is a fake one the tests move, and the vehicle's telemetry is fed as the
frames a vehicle slower than real time (a SITL on a loaded machine) sends.
"""

import types

import pytest

import hexagcs.link.telemetry as telemetry_module
from hexagcs.link.connection import MavConnection
from hexagcs.link.mav import M
from hexagcs.link.telemetry import PATIENCE_CEILING_FACTOR, PATIENCE_CEILING_S, Telemetry


class Vehicle:
    """Frames of a vehicle whose clock runs at ``speed`` times the (fake) wall clock."""

    def __init__(self, monkeypatch: pytest.MonkeyPatch, speed: float) -> None:
        self.wall = 1000.0
        monkeypatch.setattr(telemetry_module, "time", types.SimpleNamespace(
            monotonic=lambda: self.wall, time=lambda: self.wall))  # fmt: skip
        self.speed = speed
        self.ms = 50_000.0
        self.tm = Telemetry(MavConnection())
        self.mav = M.MAVLink(None, srcSystem=1, srcComponent=1)

    def _feed(self, msg) -> None:
        msg.pack(self.mav)
        self.tm._on_message(msg)

    def run(self, wall_s: float, heartbeats: bool = True, talking: bool = True) -> None:
        """``wall_s`` of wall time: ATTITUDE every 100 ms and HEARTBEAT every 1 s of its
        own time (nothing at all when not ``talking``)."""
        end = self.wall + wall_s
        step = 0.1 / self.speed
        while self.wall + step <= end + 1e-9:
            self.wall += step
            self.ms += 100.0
            if not talking:
                continue
            self._feed(M.MAVLink_attitude_message(int(self.ms), 0, 0, 0, 0, 0, 0))
            if heartbeats and int(self.ms) % 1000 == 0:
                self._feed(M.MAVLink_heartbeat_message(2, 3, 0, 0, 4, 3))
        self.wall = end


def test_a_slow_vehicle_gets_its_own_time_and_a_silent_one_the_wall_time(monkeypatch):
    v = Vehicle(monkeypatch, speed=0.2)
    v.run(2.0)
    waited = v.tm.patience(1.0)
    v.run(1.5)
    assert not waited()  # 1.5 wall s, 0.3 s of its own
    v.run(3.0)
    assert not waited()  # 4.5 wall s, 0.9 s of its own
    v.run(1.0)
    assert waited()  # 1.1 s of its own
    # A vehicle that stops talking is not waited for beyond the wall time.
    waited = v.tm.patience(1.0)
    v.run(1.01, talking=False)
    assert waited()


def test_a_vehicle_whose_clock_stands_still_is_waited_for_up_to_the_ceiling(monkeypatch):
    v = Vehicle(monkeypatch, speed=0.2)
    v.run(2.0)
    waited = v.tm.patience(1.0)
    ceiling = PATIENCE_CEILING_FACTOR * 1.0 + PATIENCE_CEILING_S
    v.speed = 0.001  # a report every 100 wall s: its clock hardly moves, it still talks
    v.wall += ceiling - 0.5
    v.tm.clock.update(int(v.ms), wall=v.wall)
    assert not waited()
    v.wall += 0.5
    assert waited()


def test_a_slow_vehicle_between_two_heartbeats_is_not_a_lost_link(monkeypatch):
    # At 0.2x real time a HEARTBEAT comes every 5 wall seconds: after 4 s the link is not
    # lost, though a wall-clock check of 3 s would say so.
    v = Vehicle(monkeypatch, speed=0.2)
    v.run(6.0)
    v.run(4.0, heartbeats=False)
    assert v.tm.heartbeat_age > 3.0 and not v.tm.heartbeat_missing(3.0)
    # Its own 3 s without a heartbeat are.
    v.run(12.0, heartbeats=False)
    assert v.tm.heartbeat_missing(3.0)


def test_a_silent_vehicle_is_a_lost_link_after_the_wall_time(monkeypatch):
    v = Vehicle(monkeypatch, speed=0.2)
    v.run(6.0)
    v.run(2.9, talking=False)
    assert not v.tm.heartbeat_missing(3.0)
    v.run(1.2, talking=False)
    assert v.tm.heartbeat_missing(3.0)
