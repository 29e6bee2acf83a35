"""The UI through a lost link: a real hexa-sitl killed and started again on its port.

The UI says LOST and stops its RC override; the restarted vehicle (same port, same state
directory) hears the UI's heartbeat and answers; the UI asks for its telemetry rates
again and streams neutral sticks with the throttle at zero (the vehicle is disarmed)
until a key moves them. What the vehicle applied is read from its own RC_CHANNELS.
"""

from __future__ import annotations

from test_tui_support import SIZE, address_of, connected, keys, run, screen_text, until

from hexagcs.link.mav import M
from hexagcs.tui.app import STREAM_RATES_HZ, HexaApp
from hexagcs.tui.reconnect import safe_throttle

SPEEDUP = 2


def test_safe_throttle():
    modes = ("STABILIZE", "ACRO")
    assert safe_throttle(False, "ALT_HOLD", modes, 0.4) == 0.0
    assert safe_throttle(True, "ALT_HOLD", modes, 0.4) == 0.5
    assert safe_throttle(True, "STABILIZE", modes, 0.4) == 0.4


def test_reconnect_after_vehicle_restart(start_sitl):
    sitl = start_sitl(speedup=SPEEDUP)
    app = HexaApp(address_of(sitl))
    rc: list[int] = []  # throttle channel as the vehicle reports applying it
    att_ms: list[int] = []  # ATTITUDE time_boot_ms

    async def body() -> None:
        async with app.run_test(size=SIZE) as pilot:
            await connected(pilot)
            v = app.vehicle
            tm = v.telemetry
            v.subscribe(lambda m: rc.append(m.chan3_raw), ("RC_CHANNELS",))
            v.subscribe(lambda m: att_ms.append(m.time_boot_ms), ("ATTITUDE",))
            assert await until(pilot, lambda: v.manual.running and v.manual.sent > 5), [
                n.text for n in app.notes
            ]

            # A throttle the vehicle applies: 55 %.
            await keys(pilot, "h", "w")
            assert await until(pilot, lambda: app.transmitter.throttle == 0.55, 5)
            assert await until(pilot, lambda: tm.rc_channels[2] == 1550, 30), (
                tm.rc_channels[:4],
                [n.text for n in app.notes][-3:],
            )
            assert app.link_watch.losses == 0

            # The vehicle process dies: LOST, and the override stops.
            sitl.stop()
            assert await until(pilot, lambda: "LOST" in screen_text(app), 15), screen_text(app)
            # (the watch decides on two looks a quarter second apart, each wanting 4 s of
            # silence since the vehicle's last message, which a dying SITL can send after
            # its last heartbeat: the status line's LOST comes first, by up to seconds on
            # a loaded machine)
            assert await until(pilot, lambda: not v.manual.running, 10)
            rc.clear()
            att_ms.clear()
            screens = list(app.screen_stack)

            # Started again where it was: the UI's heartbeat finds it, nobody else calls.
            start_sitl(speedup=SPEEDUP, state_dir=sitl.state_dir, port=sitl.port)
            assert await until(pilot, lambda: app.link_watch.returns == 1, 60), (
                app.link_watch.lost,
                tm.heartbeat_age,
            )
            assert app.link_watch.sent_while_lost == 0  # nothing went out while lost
            assert app.vehicle is v and list(app.screen_stack) == screens
            assert await until(pilot, lambda: "● LINK" in screen_text(app), 5)

            # Neutral sticks, throttle at zero: the vehicle reports 1000 µs, never 1550.
            assert await until(pilot, lambda: 1000 in rc, 10), rc
            assert 1550 not in rc, rc

            # Telemetry at the rate asked for again (the restarted vehicle defaults to 10 Hz),
            # counted in frames received: a loaded ground station decodes fewer.
            start = att_ms[-1]
            frames0 = v.conn.frame_counts[M.MAVLINK_MSG_ID_ATTITUDE]
            assert await until(pilot, lambda: att_ms[-1] - start >= 2000, 20)
            frames = v.conn.frame_counts[M.MAVLINK_MSG_ID_ATTITUDE] - frames0
            hz = frames / ((att_ms[-1] - start) / 1000.0)
            want = STREAM_RATES_HZ[M.MAVLINK_MSG_ID_ATTITUDE]
            assert hz >= 0.8 * want, (hz, want)

            # The sticks move again when the pilot moves them.
            await keys(pilot, "w")
            assert await until(pilot, lambda: tm.rc_channels[2] == 1050, 10), tm.rc_channels[:4]
            assert 1550 not in rc
            assert any("link LOST" in n.text for n in app.notes)
            assert any("link back" in n.text for n in app.notes)

    run(body())
