"""csfc built-in examples plugins."""
