"""Simulation layer: the closed loop, its compiled twin, the recorded trajectory, metrics.

Holds :mod:`twin.sim.trajectory` (:class:`~twin.sim.trajectory.Trajectory` and what both loops
share), :mod:`twin.sim.loop` (the Python loop, the oracle), :mod:`twin.sim.fast` (the
compiled driver) with :mod:`twin.sim.kernels` (numba; its only importer),
:mod:`twin.sim.metrics` and :mod:`twin.sim.simulate` (the entry point
:func:`~twin.sim.simulate.simulate`, which picks the loop). No I/O. Layer 5: it may import
:mod:`twin.config`, :mod:`twin.plant`, :mod:`twin.control` and :mod:`twin.io`, never
:mod:`twin.studies` or :mod:`twin.cli`. trajectory sits below loop and fast, and
neither of those imports the other.
"""
