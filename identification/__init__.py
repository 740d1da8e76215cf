"""vscreen.identification."""
