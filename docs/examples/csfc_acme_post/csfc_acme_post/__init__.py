"""Postprocessor for the Acme CNC-5 controller dialect (a csfc plugin)."""
