"""vscreen.reports."""
