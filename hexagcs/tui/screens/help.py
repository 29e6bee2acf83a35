"""Help: keys and screens, as a modal over the current screen."""

from __future__ import annotations

from textual.app import ComposeResult
from textual.binding import Binding
from textual.containers import VerticalScroll
from textual.screen import ModalScreen
from textual.widgets import Markdown

HELP = """\
# hexagcs fly

**Screens**: F2 flight · F3 parameters · F4 logs · F5 campaign · F1 help · Ctrl+Q quit

## Flying (flight screen)

| Key | Stick / action |
|---|---|
| ↑ ↓ | pitch forward (nose down) / back |
| ← → | roll left / right |
| a d | yaw left / right |
| w s | throttle up / down (5 %, holds) |
| h z | throttle to mid / to zero |
| c | centre roll, pitch, yaw |
| r x | arm / disarm |
| 1 2 3 4 | STABILIZE · ALT_HOLD · LOITER · LAND |
| Space | **emergency**: sticks centred, LAND |
| g | plots: rates ↔ angles |

Roll, pitch and yaw spring back to centre about 0.3 s after the last key repeat;
throttle stays where it was put. Arming in STABILIZE wants throttle at zero (z), in
ALT_HOLD and LOITER at most mid (h), where the stick holds altitude.

## Parameters (F3)

Type to filter, Enter on a row to edit, Ctrl+L load a .param file, Ctrl+S save,
Ctrl+R fetch again.

## Logs (F4)

Ctrl+R list, Enter download the selected log, Ctrl+E erase all logs.

## Campaign (F5)

Pick a mission and press Enter to fly it, Ctrl+A aborts; after identification and
tuning, Ctrl+U uploads the gains (after a confirmation).

Press Escape or F1 to close this help.
"""


class HelpScreen(ModalScreen[None]):
    """Keys and screens."""

    BINDINGS = [
        Binding("escape", "dismiss", "Close"),
        Binding("f1", "dismiss", "Close", show=False),
        Binding("q", "dismiss", "Close", show=False),
    ]

    def compose(self) -> ComposeResult:
        with VerticalScroll(id="help-box"):
            yield Markdown(HELP, id="help-text")
