"""hexagcs against a real ArduCopter SITL (``HEXAGCS_ARDUCOPTER``): link and parameters.

One vehicle serves the module; its tests run in order.
"""

from __future__ import annotations

import asyncio

from hexagcs.vehicle import connect


def run(coro):
    return asyncio.run(coro)


def test_heartbeat_is_an_ardupilot_hexarotor(arducopter_module):
    async def go():
        v = await connect(arducopter_module.address, timeout=30)
        try:
            return v.telemetry.autopilot, v.telemetry.mav_type
        finally:
            await v.close()

    ids = run(go())
    assert ids == (3, 13), arducopter_module.output()  # MAV_AUTOPILOT_ARDUPILOTMEGA, HEXAROTOR


def test_every_parameter_fetched_and_one_set_verified(arducopter_module):
    async def go():
        v = await connect(arducopter_module.address, timeout=30)
        try:
            values = await v.param.fetch_all(timeout=60)
            confirmed = await v.param.set("ATC_RAT_RLL_P", 0.14)
            reread = await v.param.get("ATC_RAT_RLL_P")
            return values, confirmed, reread
        finally:
            await v.close()

    values, confirmed, reread = run(go())
    assert len(values) == 1354
    assert abs(values["ATC_RAT_RLL_P"] - 0.135) < 1e-6
    assert abs(confirmed - 0.14) < 1e-6 and abs(reread - 0.14) < 1e-6
