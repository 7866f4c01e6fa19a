"""csfc's built-in path strategies: csfc, adaptive-sfc, zigzag, spiral and hilbert.

Each strategy orders the CC points of a grid (cell centres or nodes) into a
:class:`~csfc_core.contracts.model.Toolpath`; :mod:`.cover_merge` is the graph
algorithm behind ``csfc`` and ``adaptive-sfc``.
"""
