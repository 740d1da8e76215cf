"""vscreen.cli."""
