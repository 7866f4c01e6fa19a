"""csfc's built-in orientation policies: the dressup that turns a CC path into a CL path."""
