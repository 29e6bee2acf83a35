"""Parameters screen against a real hexa-sitl: filter, verified edit, refusal, files."""

from __future__ import annotations

from test_tui_support import (
    SIZE,
    address_of,
    connected,
    keys,
    run,
    screen_text,
    screenshot,
    type_text,
    until,
)

from hexagcs.paramfile import load
from hexagcs.tui.app import HexaApp
from hexagcs.tui.screens.dialogs import PromptScreen
from hexagcs.tui.screens.params import ParamsScreen, format_value, matches


def test_helpers():
    assert format_value(3.0, True) == "3"
    assert format_value(0.00123, False) == "0.00123"
    assert matches("ATC_RAT_RLL_P", "roll rate P gain", "rll p")
    assert matches("ATC_RAT_RLL_P", "roll rate P gain", "ROLL gain")
    assert not matches("ATC_RAT_PIT_P", "pitch rate P gain", "rll")


async def _edit(pilot, text: str) -> None:
    """Enter on the table's row, replace the prompt's text, Enter."""
    app = pilot.app
    await keys(pilot, "enter")
    assert await until(pilot, lambda: isinstance(app.screen, PromptScreen), 5)
    await keys(pilot, "end", "ctrl+u")  # clear the field: delete to the start of the line
    await type_text(pilot, text)
    await keys(pilot, "enter")
    assert await until(pilot, lambda: isinstance(app.screen, ParamsScreen), 5)


def test_edit_parameters(start_sitl, tmp_path):
    sitl = start_sitl(speedup=5)
    app = HexaApp(address_of(sitl))

    async def body() -> None:
        async with app.run_test(size=SIZE) as pilot:
            await connected(pilot)
            await keys(pilot, "f3")
            assert await until(pilot, lambda: isinstance(app.screen, ParamsScreen), 5)
            screen = app.screen
            tm = app.vehicle.telemetry
            assert await until(pilot, lambda: screen.fetched, 20, tm)
            assert await until(pilot, lambda: bool(screen.meta), 20, tm)
            result = screen.query_one("#param-result")

            # Filter down to one parameter, then into the table.
            await type_text(pilot, "rat rll p")
            await keys(pilot, "enter")
            await pilot.pause(0.2)
            text = screen_text(app)
            assert "ATC_RAT_RLL_P" in text and "ATC_RAT_PIT_P" not in text, text
            assert "roll rate P gain" in text
            svg = screenshot(app, tmp_path / "params.svg")
            assert "ATC_RAT_RLL_P" in svg

            # A value in range: set, and confirmed by the vehicle's echo.
            await _edit(pilot, "12.5")
            assert await until(pilot, lambda: "confirmed" in str(result.render()), 10, tm)
            assert "✓ ATC_RAT_RLL_P = 12.5" in screen_text(app)
            assert app.vehicle.param.cache["ATC_RAT_RLL_P"].value == 12.5

            # Out of range: refused, with the vehicle's reason; the old value stays.
            await _edit(pilot, "5000")
            assert await until(pilot, lambda: "refused" in str(result.render()), 10, tm)
            shown = screen_text(app)
            assert "kept 12.5" in shown and "outside" in shown, shown

            # Not a number: caught before anything is sent.
            await _edit(pilot, "fast")
            assert "not a number" in str(result.render())

            # Save to a file, change the file, load it back.
            path = tmp_path / "saved.param"
            await keys(pilot, "ctrl+s")
            assert await until(pilot, lambda: isinstance(app.screen, PromptScreen), 5)
            await keys(pilot, "end", "ctrl+u")
            await type_text(pilot, str(path))
            await keys(pilot, "enter")
            assert await until(pilot, lambda: path.exists(), 10)
            assert load(path)["ATC_RAT_RLL_P"] == 12.5
            path.write_text("ATC_RAT_RLL_P 11\nATC_RAT_PIT_P 9000\n")
            await keys(pilot, "ctrl+l")
            assert await until(pilot, lambda: isinstance(app.screen, PromptScreen), 5)
            await keys(pilot, "end", "ctrl+u")
            await type_text(pilot, str(path))
            await keys(pilot, "enter")
            assert await until(pilot, lambda: "refused" in str(result.render()), 10, tm)
            assert "1 set" in str(result.render()) and "ATC_RAT_PIT_P" in str(result.render())

    run(body())
    client = sitl.client()
    assert client.param_get("ATC_RAT_RLL_P").param_value == 11.0
