"""Plant layer: the physics of the flexible joint and its PMSM, and the engines that step it.

Holds :mod:`twin.plant.model` (the plant matrices of eq. (1)-(4) and the extended system (7)),
:mod:`twin.plant.disturbance` (realisation of the exogenous disturbance (5) and of the plain
signals), :mod:`twin.plant.engines` (the reference engine and the MuJoCo engines; MuJoCo is
imported only by :mod:`twin.plant.engines.mujoco` and :mod:`twin.plant.engines.native`),
:mod:`twin.plant.sensors` (what a drive measures: encoders, current sensor, velocity estimates,
latency; off by default) and
``models/flex_joint.xml`` (the MJCF template, a package resource). Layer 2: it may import
:mod:`twin.config` and :mod:`twin.errors`, never :mod:`twin.control` or above.
"""
