"""Resource caps of one run, checked before the run allocates anything.

:func:`check_run` compares the physics steps and the noise samples a scenario will need with
the caps of :class:`twin.config.limits.Limits` (defaults, flags and reasons there). The CLI
calls it right after parsing; :func:`twin.studies.campaign.load_campaign` for every run of a
campaign. Layer 5 (sim); no I/O.
"""

from __future__ import annotations

from twin.config import Scenario
from twin.config.disturbance import NoiseParams
from twin.config.limits import DEFAULT_LIMITS, Limits
from twin.errors import ConfigError
from twin.plant.disturbance import noise_sample_count

__all__ = ["check_run"]


def check_run(scenario: Scenario, limits: Limits = DEFAULT_LIMITS) -> None:
    """Raise ConfigError (exit 2) if ``scenario`` needs more than ``limits`` allow."""
    sim = scenario.simulation
    steps = sim.n_steps + 1  # the σ2 grid k·dt, k = 0..n_steps
    if steps > limits.steps:
        raise ConfigError(
            f"simulation.duration / simulation.dt must give at most {limits.steps} physics "
            f"steps (raise the cap with --max-steps); got {sim.duration:g} s / {sim.dt:g} s = "
            f"{steps} steps")
    d = scenario.disturbance
    if isinstance(d, NoiseParams):
        fs, n = noise_sample_count(d, sim.duration)
        if not n <= limits.noise_samples:
            raise ConfigError(
                f"disturbance.bandwidth_hz · simulation.duration must give at most "
                f"{limits.noise_samples} noise samples (raise the cap with --max-noise-samples)"
                f"; got {d.bandwidth_hz:g} Hz (fs = {fs:g} Hz) over {sim.duration:g} s = "
                f"{n:.4g} samples")
