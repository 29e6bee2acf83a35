"""Help: keys and screens, as a modal over the current screen, sized for 80×24."""

from __future__ import annotations

from textual.app import ComposeResult
from textual.binding import Binding
from textual.containers import VerticalScroll
from textual.screen import ModalScreen
from textual.widgets import Static

HELP = """\
[b]hexagcs fly[/b]                                             Escape closes
F2 fly  F3 params  F4 logs  F5 camp  F6 tune  F8 export  F1 help  ^Q quit

[b]Flight[/b]: the keys are a transmitter (mode 2)
  ↑ ↓  pitch forward (nose down) / back  r    arm     x  disarm
  ← →  roll left / right                 1 2  STABILIZE  ALT_HOLD
  a d  yaw left / right                  3 4  LOITER     LAND
  w s  throttle up / down 5 % (holds)    c    centre  g  plots rate/angle
  h z  throttle to mid / to zero         [b]Space  emergency: centre, LAND[/b]
Roll, pitch and yaw spring back about 0.3 s after the last key repeat;
throttle stays. STABILIZE arms at zero throttle (z), ALT_HOLD and LOITER
at mid or less (h), where the throttle stick holds altitude.

[b]Parameters[/b] type to filter, Enter edits the row, Ctrl+R fetch,
           Ctrl+L load a .param file, Ctrl+S save one
[b]Logs[/b]       Enter downloads the row, Ctrl+X cancels, Ctrl+E erases
           all, Ctrl+R lists again
[b]Campaign[/b]   Enter flies the mission (after a confirmation), Ctrl+X
           aborts and lands, Ctrl+T identifies and tunes, v plot,
           p pole λ and m, Ctrl+U uploads the gains (confirmed),
           Ctrl+O opens a campaign directory, Ctrl+G designs to F6
[b]Tuning[/b]     ←→ axis, ↑↓ gain, + − nudge by the step, s step size,
           l lock roll and pitch, Enter types a value, Ctrl+U uploads
           and reads back, Ctrl+R reverts, Ctrl+S saves, t step, b doublet,
           v verifies a design handed over from the campaign screen,
           A autotunes (campaign, identify, design, upload, verify),
           Escape stops it (the vehicle lands)
F8 saves the screen as SVG (and the tuning screen's data as CSV) in exports/"""


class HelpScreen(ModalScreen[None]):
    """Keys and screens."""

    BINDINGS = [
        Binding("escape", "dismiss", "Close"),
        Binding("f1", "dismiss", "Close", show=False),
        Binding("q", "dismiss", "Close", show=False),
    ]

    def compose(self) -> ComposeResult:
        with VerticalScroll(id="help-box"):
            yield Static(HELP, id="help-text")
