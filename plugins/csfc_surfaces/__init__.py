"""csfc built-in surfaces plugins."""
