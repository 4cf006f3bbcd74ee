"""Backends: the only code of isoplan that touches a world (simulator, robot, logs).

A backend implements :class:`isoplan.backends.base.Backend` and is registered under the
entry-point group ``isoplan.backends``. In-tree: ``drake``, ``zenoh``, ``replay``.
"""
