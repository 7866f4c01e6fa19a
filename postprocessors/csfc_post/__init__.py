"""csfc built-in postprocessors: one module per controller dialect."""
