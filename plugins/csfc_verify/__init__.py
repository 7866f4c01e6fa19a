"""csfc built-in verifiers: virtual machining of CL paths."""
