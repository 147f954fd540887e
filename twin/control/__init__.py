"""Control layer: what computes the voltage from the measured state.

Holds :mod:`twin.control.gains` (the gains K, L, G1, P1, P2 and the shipped designs in
``data/gains-*.json``), :mod:`twin.control.observer` (the disturbance observer (9) with the
adaptive law (17)), :mod:`twin.control.controller` (the DOBC (10) and its sampled-loop math),
:mod:`twin.control.baselines` (PID, ADRC, LQR), :mod:`twin.control.synthesis` (the LMI
synthesis (16), (29), (30)) and :mod:`twin.control.planning` (the minimum-time bound and the
planned reference); the last two are the only importers of cvxpy. Layer 3: it may import
:mod:`twin.config` and :mod:`twin.plant`, never :mod:`twin.io`, :mod:`twin.sim` or above.
"""
