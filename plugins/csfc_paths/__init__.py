"""csfc built-in paths plugins."""
