"""Studies layer: experiments built from many simulations.

Holds :mod:`twin.studies.crosscheck` (engines against each other), :mod:`twin.studies.reproduce`
(the paper's figures and verdicts), :mod:`twin.studies.campaign` (controllers × disturbances ×
parameter errors × engines; shipped configurations in ``campaigns/*.toml``) and
:mod:`twin.studies.bench` (throughput measurements) and :mod:`twin.studies.limits` (the
minimum-time bound of a scenario). Layer 6: it may import every layer below
(:mod:`twin.config`, :mod:`twin.plant`, :mod:`twin.control`, :mod:`twin.io`, :mod:`twin.sim`),
never :mod:`twin.cli`.
"""
