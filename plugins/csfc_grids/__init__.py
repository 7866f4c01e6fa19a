"""csfc built-in grids plugins."""
