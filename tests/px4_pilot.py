"""A ground station flying a PX4 SITL with its sticks until it is killed (for the
kill -9 failsafe test): ``python px4_pilot.py ADDRESS SAVED.json``.

It sets the profile's flight parameters (their old values go to SAVED.json first, for the
test to restore), streams MANUAL_CONTROL, arms in POSCTL, climbs past 3 m, prints
"hovering" and hovers on with the sticks centred until it dies.
"""

from __future__ import annotations

import asyncio
import json
import sys

from hexagcs.vehicle import connect

CLIMB_TO_M = 3.0


async def fly(address: str, saved: str) -> None:
    v = await connect(address, timeout=30)
    tm = v.telemetry
    values = await v.param.fetch_all()
    await tm.wait_for(lambda t: t.clock.measured >= 0.5, 10)  # its speed
    wanted = v.profile.flight_params(values, tm.clock.speed)
    with open(saved, "w") as fh:
        json.dump({n: values[n] for n in wanted}, fh)
    report = await v.param.upload(wanted)
    if not report.ok:
        raise SystemExit(f"flight parameters not set: {report.as_dict()}")
    v.manual.sticks.set(throttle=0.5)
    v.manual.start(rate_hz=20)
    await v.action.set_mode("POSCTL")
    await v.arm(ready_timeout=60)
    v.manual.sticks.set(throttle=0.8)
    await tm.wait_for(lambda t: t.altitude > CLIMB_TO_M, 60)
    v.manual.sticks.set(throttle=0.5)
    print("hovering", tm.altitude, flush=True)
    await tm.sleep(600, timeout=600)


if __name__ == "__main__":
    asyncio.run(fly(sys.argv[1], sys.argv[2]))
