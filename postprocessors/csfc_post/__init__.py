"""csfc built-in postprocessors: one module per controller dialect.

``linuxcnc`` and ``fanuc`` (:mod:`csfc_post.gcode`), ``heidenhain``,
``sinumerik``, ``apt-cl`` (with :func:`csfc_post.apt.read_cldata`), ``dxf``
and ``csv``; shared feed and number formatting in :mod:`csfc_post._common`.
"""
