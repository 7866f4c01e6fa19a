"""csfc built-in cutters plugins."""
