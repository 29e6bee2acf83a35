"""Placeholder."""

from textual.screen import Screen
from textual.widgets import Footer, Static


class LogsScreen(Screen):
    def compose(self):
        yield Static("logs")
        yield Footer()
