"""Mean free-space reward per push (paper Eq. 1) of push policies on fixed evaluation heaps.

Every policy meets the same heaps and the same OOIs: episode i resets with ``seed=i`` and the scene seed
``EVAL_SEED_OFFSET + i`` (disjoint from training heaps). Compared: the learned policy (deterministic), random
pushes (uniform actions, seeded) and the FSP (an FSP that finds no push scores like an infeasible push).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from mssearch.eval.evaluator import EVAL_SEED_OFFSET
from mssearch.policies.fsp import FreeSpacePushPolicy
from mssearch.rl.push_env import PushEnv


def mean_reward_per_push(env: PushEnv, choose: Callable[[PushEnv, np.ndarray], Any], episodes: int) -> float:
    """Run ``episodes`` fixed episodes; ``choose(env, observation)`` returns an action vector or a plan."""
    total, pushes = 0.0, 0
    for episode in range(episodes):
        observation, _ = env.reset(seed=episode, options={"scene_seed": EVAL_SEED_OFFSET + episode})
        done = False
        while not done:
            choice = choose(env, observation)
            if isinstance(choice, np.ndarray):
                observation, reward, terminated, truncated, _ = env.step(choice)
            elif choice is None:
                observation, reward, terminated, truncated, _ = env.step_push(None)
            else:
                observation, reward, terminated, truncated, _ = env.step_push(
                    np.asarray(choice.start), choice.direction, choice.yaw
                )
            total += reward
            pushes += 1
            done = terminated or truncated
    return total / max(1, pushes)


def baselines(env: PushEnv, episodes: int) -> dict[str, float]:
    """Random pushes and the FSP on the evaluation heaps."""
    rng = np.random.default_rng(0)
    fsp = FreeSpacePushPolicy(env.cfg.fsp)
    return {
        "random_reward_per_push": mean_reward_per_push(
            env, lambda e, o: rng.uniform(-1, 1, 6).astype(np.float32), episodes
        ),
        "fsp_reward_per_push": mean_reward_per_push(env, lambda e, o: fsp.plan(e._scene, e.ooi), episodes),
    }
