"""The campaign screen's tune on a campaign flown by a real ArduCopter SITL
(``HEXAGCS_ARDUCOPTER``) designs ArduCopter's gains: AC_PID's parameters at its loop rate,
none of hexa-sitl's."""

from __future__ import annotations

import asyncio

from arducopter import MANUAL_THROTTLE_SPEEDUP
from test_arducopter_campaign import MISSION
from test_tui_support import SIZE, connected, keys, run, until

from hexagcs.campaigns.mission import parse_mission
from hexagcs.campaigns.runner import Options, run_campaign
from hexagcs.tui.app import HexaApp
from hexagcs.tui.screens.campaign import CampaignScreen


def test_the_ui_tunes_an_arducopter_campaign_for_arducopter(start_arducopter, tmp_path):
    sitl = start_arducopter(speedup=MANUAL_THROTTLE_SPEEDUP)  # SYSTEMID from STABILIZE
    src = tmp_path / "ac_test.toml"
    src.write_text(MISSION)
    out = tmp_path / "camp"
    result = asyncio.run(
        run_campaign(parse_mission(MISSION, src), out, Options(address=sitl.address))
    )
    assert result.manifest["status"] == "complete", result.manifest.get("reason")
    app = HexaApp(sitl.address, missions_dir=tmp_path)

    async def body() -> None:
        async with app.run_test(size=SIZE) as pilot:
            await connected(pilot)
            await keys(pilot, "f5")
            assert await until(pilot, lambda: isinstance(app.screen, CampaignScreen), 5)
            screen = app.screen
            screen.analyse(out)
            assert await until(pilot, lambda: bool(screen.results), 300, cpu=True)
            (roll,) = screen.results
            assert roll.axis == "roll" and roll.gains, (roll.error, roll.warnings)
            names = set(roll.gains)
            # AC_PID's terms, its filters and the acceleration limit that shapes its target
            assert {"ATC_RAT_RLL_P", "ATC_RAT_RLL_FF", "ATC_RAT_RLL_FLTD"} <= names
            assert not any(n.endswith(("_MU", "_SPW")) for n in names), names
            assert roll.controller is not None and roll.controller.rate_hz >= 300
            assert roll.controller.out_max == 1.0  # normalised output, not hexa-sitl's %

    run(body())
