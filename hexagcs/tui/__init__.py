"""Terminal UI of the ground station: ``hexagcs fly`` (Textual)."""
