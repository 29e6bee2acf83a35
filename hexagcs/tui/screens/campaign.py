"""Placeholder."""

from textual.screen import Screen
from textual.widgets import Footer, Static


class CampaignScreen(Screen):
    def compose(self):
        yield Static("campaign")
        yield Footer()
