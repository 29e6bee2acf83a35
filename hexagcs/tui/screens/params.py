"""Placeholder."""

from textual.screen import Screen
from textual.widgets import Footer, Static


class ParamsScreen(Screen):
    def compose(self):
        yield Static("params")
        yield Footer()
