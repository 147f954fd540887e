"""Gymnasium environments of the twin (extra ``twin[gym]``).

Importing this package registers, in Gymnasium's registry:

- ``twin/FlexJoint-v0``: scenario ``paper-ah`` (the attenuated-harmonic disturbance);
- ``twin/FlexJoint-<Kind>-v0`` for each disturbance kind: ``AH``, ``ITW``, ``WN`` (the
  paper's three models with their gains), ``None``, ``Step``, ``Sine``, ``Triangle``,
  ``Noise`` (the CLI's default signals, DOBC gains of ``paper-ah``).

Registered defaults: episodes of 10 s, one step = 1 ms (ten control periods); every keyword
of :class:`twin.gym.env.FlexJointEnv` can be passed to ``gymnasium.make``. Each id also has a
vector entry point (:class:`twin.gym.vector.FlexJointVectorEnv`: N sub-environments with
every option of the single env, sub-environment i seeded ``seed + i``; voltage actions on the
true state batched with numpy): ``gymnasium.make_vec(id, num_envs=N,
vectorization_mode="vector_entry_point")``.

Layer 6 (with :mod:`twin.studies`); imports gymnasium at module level (only this package).
"""

from __future__ import annotations

from gymnasium.envs.registration import register, registry

from twin.gym.env import ACTIONS, OBSERVATIONS, FlexJointEnv, RewardWeights
from twin.gym.vector import FlexJointVectorEnv

__all__ = ["ACTIONS", "ENV_IDS", "OBSERVATIONS", "FlexJointEnv", "FlexJointVectorEnv",
           "RewardWeights"]

#: Registered defaults: episode length [s] and step length [s].
DEFAULT_KWARGS = {"duration": 10.0, "action_period": 1e-3}

_VARIANTS = {
    "twin/FlexJoint-v0": {"scenario": "paper-ah"},
    "twin/FlexJoint-AH-v0": {"scenario": "paper-ah"},
    "twin/FlexJoint-ITW-v0": {"scenario": "paper-itw"},
    "twin/FlexJoint-WN-v0": {"scenario": "paper-wn"},
    **{f"twin/FlexJoint-{kind.capitalize()}-v0": {"scenario": "paper-ah", "disturbance": kind}
       for kind in ("none", "step", "sine", "triangle", "noise")},
}
#: Every id this package registers.
ENV_IDS = tuple(_VARIANTS)

for _id, _kwargs in _VARIANTS.items():
    if _id not in registry:
        register(id=_id, entry_point="twin.gym.env:FlexJointEnv",
                 vector_entry_point="twin.gym.vector:FlexJointVectorEnv",
                 kwargs={**DEFAULT_KWARGS, **_kwargs})
