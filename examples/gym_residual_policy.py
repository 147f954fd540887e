"""A Gymnasium episode: a residual policy on top of the DOBC, against the DOBC alone.

Run: ``python examples/gym_residual_policy.py --out DIR`` (needs ``twin[gym]``); writes
DIR/returns.json with the two episode returns.
"""

import argparse
import json
from pathlib import Path

import gymnasium as gym
import numpy as np

import twin.gym  # noqa: F401 - registers twin/FlexJoint-v0 and its variants

parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
parser.add_argument("--out", default="example-output", help="output folder")
args = parser.parse_args()
out = Path(args.out)
out.mkdir(parents=True, exist_ok=True)


def episode(policy) -> float:
    env = gym.make("twin/FlexJoint-v0", action="residual", duration=2.0)
    obs, _ = env.reset(seed=0)
    total, done = 0.0, False
    while not done:
        obs, reward, terminated, truncated, _ = env.step(policy(obs))
        total += reward
        done = terminated or truncated
    return total


returns = {
    "dobc alone (zero residual)": episode(lambda obs: np.zeros(1)),
    # a naive damping term on the link velocity [V per rad/s]
    "dobc + damping residual": episode(lambda obs: np.array([-0.01 * obs[1]])),
}
for name, value in returns.items():
    print(f"{name:28s} return {value:9.3f}")
(out / "returns.json").write_text(json.dumps(returns, indent=2))
print(f"wrote {out / 'returns.json'}")
