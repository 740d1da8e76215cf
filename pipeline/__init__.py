"""vscreen.pipeline."""
