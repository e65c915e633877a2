"""Mean free-space reward per push (paper Eq. 1) of push policies on fixed evaluation heaps.

Every policy meets the same heaps and the same OOIs: episode i resets with ``seed=i`` and the scene seed of the i-th
heap of the ``validation`` split (``mssearch/seeds.py``; disjoint from training and test heaps). Compared: the
learned policy (deterministic, as trained), random pushes (uniform actions, seeded) and the FSP (an FSP that finds
no push scores like an infeasible push). :func:`compare` and :func:`plugin_reward_per_push` add the learned plug-in
with its wall fallback (the deterministic push or, when that meets a wall, the critic's best feasible draw;
mssearch/policies/learned_push.py) and, as its fair baseline, random pushes drawn until one passes the same wall
check (as many tries as the plug-in has candidates), and the deterministic push projected clear of the walls as
``sac.wall_projection`` does in training. A stronger hand-made baseline: random clear pushes that start near the
OOI (``NEAR_RADIUS``). And the critic alone as a planner (:func:`critic_best`), which tells what the critic learned
apart from what the actor made of it."""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
import pandas as pd

from mssearch.policies.fsp import FreeSpacePushPolicy
from mssearch.policies.learned.push import LearnedPushPolicy
from mssearch.policies.setups import GRASP_THRESHOLDS
from mssearch.rl.push.env import PushEnv, WallProjection
from mssearch.seeds import Split, split_seeds


def mean_reward_per_push(env: PushEnv, choose: Callable[[PushEnv, np.ndarray], Any], episodes: int) -> float:
    """Run ``episodes`` fixed episodes; ``choose(env, observation)`` returns an action vector or a plan."""
    return float(np.mean(push_rewards(env, choose, episodes)["reward"]))


def push_rewards(env: PushEnv, choose: Callable[[PushEnv, np.ndarray], Any], episodes: int) -> dict[str, list]:
    """Every push's reward, whether it was executed, its Eq. 1 term and the OOI's grasp value before and after it
    (``push_env.grasp_gain`` > 0; else 0), over ``episodes`` fixed episodes (see the module)."""
    rewards: list[float] = []
    executed: list[bool] = []
    eq1: list[float] = []
    before: list[float] = []
    after: list[float] = []
    for episode, scene_seed in enumerate(split_seeds(Split.validation, episodes)):
        observation, info = env.reset(seed=episode, options={"scene_seed": scene_seed})
        value = float(info.get("grasp_value", 0.0))  # a stand-in env without the grasp term: 0
        done = False
        while not done:
            choice = choose(env, observation)
            if isinstance(choice, np.ndarray):
                observation, reward, terminated, truncated, info = env.step(choice)
            elif choice is None:
                observation, reward, terminated, truncated, info = env.step_push(None)
            else:
                observation, reward, terminated, truncated, info = env.step_push(
                    np.asarray(choice.start), choice.direction, choice.yaw
                )
            rewards.append(float(reward))
            executed.append(bool(info["executed"]))
            eq1.append(float(info.get("eq1", 0.0)))
            before.append(value)
            value = float(info.get("grasp_value", 0.0))
            after.append(value)
            done = terminated or truncated
    return {"reward": rewards, "executed": executed, "eq1": eq1, "value_before": before, "value_after": after}


Chooser = Callable[[PushEnv, np.ndarray], Any]
# A hand-made baseline a learned policy should beat: random clear pushes that start within NEAR_RADIUS of the OOI
# (relative units; the crop's half-width is 1), where random pushes gain free space (docs/push_training/).
NEAR_RADIUS = 0.6
NEAR_TRIES = 200


def baseline_choosers(env: PushEnv, tries: int) -> dict[str, Chooser]:
    """Random pushes, random pushes filtered by the wall check (the first of ``tries`` that clears it; the
    learned plug-in's own candidate count), random clear pushes starting near the OOI (``NEAR_RADIUS``) and the
    FSP, each with its own seeded generator."""
    rng, filtered, near = np.random.default_rng(0), np.random.default_rng(0), np.random.default_rng(0)
    fsp = FreeSpacePushPolicy(env.fsp)
    return {
        "random": lambda e, o: rng.uniform(-1, 1, 6).astype(np.float32),
        "random_feasible": lambda e, o: random_feasible(e, filtered, tries),
        "random_near": lambda e, o: random_feasible(e, near, NEAR_TRIES, NEAR_RADIUS),
        "fsp": lambda e, o: fsp.plan(e._scene, e.ooi),
    }


def baselines(env: PushEnv, episodes: int, tries: int = 17) -> dict[str, float]:
    """Mean reward per push of :func:`baseline_choosers` on the evaluation heaps, as ``<name>_reward_per_push``."""
    return {
        f"{name}_reward_per_push": mean_reward_per_push(env, choose, episodes)
        for name, choose in baseline_choosers(env, tries).items()
    }


def plugin_reward_per_push(env: PushEnv, policy: LearnedPushPolicy, episodes: int) -> float:
    """Mean reward per push of the learned plug-in's ``plan`` (with ``policy.samples`` fallback draws)."""
    return mean_reward_per_push(env, lambda e, o: policy.plan(e._scene, e.ooi), episodes)


def policy_reward_per_push(env: PushEnv, policy: LearnedPushPolicy, episodes: int) -> float:
    """Mean reward per push of the learned policy's deterministic action, as trained (no wall check)."""
    return mean_reward_per_push(env, lambda e, o: deterministic(policy, e), episodes)


def deterministic(policy: LearnedPushPolicy, env: PushEnv) -> np.ndarray:
    """The policy's deterministic action for the env's OOI, on the observation the policy was trained on (an
    export from before ``push_env.OBSERVATION`` observes the plain height crop, not the env's)."""
    return policy.act(policy.observation(env._scene, env._centre))[0]


def random_feasible(env: PushEnv, rng: np.random.Generator, tries: int, radius: float | None = None) -> np.ndarray:
    """A uniform random action, redrawn up to ``tries`` times until its push passes the bin-wall check (and, with
    ``radius``, starts within ``radius`` of the crop's centre, the OOI, in the action's relative units)."""
    for _ in range(tries):
        action = rng.uniform(-1, 1, 6).astype(np.float32)
        if radius is not None and math.hypot(action[0], action[1]) >= radius:
            continue
        if env.clears_walls(action):
            break
    return action


# The grasp value from which the OOI counts as graspable in :func:`compare`: the heuristic ASP's threshold for the
# learned grasp.
GRASPABLE = GRASP_THRESHOLDS["learned"]
# The critic alone, as a planner: its best of this many uniform draws that clear the walls (fresh draws per push).
CRITIC_DRAWS = 64


def critic_best(policy: LearnedPushPolicy, rng: np.random.Generator, draws: int = CRITIC_DRAWS) -> Chooser:
    """A chooser that plans with the learned critic alone: of ``draws`` uniform actions, the clear one (wall check)
    whose Q is highest; the first draw when none is clear. Separates what the critic knows from what the actor
    learned of it."""

    def choose(env: PushEnv, observation: np.ndarray) -> np.ndarray:
        actions = rng.uniform(-1, 1, (draws, 6)).astype(np.float32)
        clear = np.array([env.clears_walls(action) for action in actions])
        if not clear.any():
            return actions[0]
        candidates = actions[clear]
        values = policy.values(policy.observation(env._scene, env._centre), candidates)
        return candidates[int(np.argmax(values))]

    return choose


def compare(env: PushEnv, policy: LearnedPushPolicy, episodes: int) -> pd.DataFrame:
    """One row per push policy on the same ``episodes`` evaluation heaps: pushes, executed share, mean reward
    per push (cm of free space, Eq. 1; an infeasible push costs ``push_env.infeasible_penalty``; with
    ``push_env.grasp_gain`` its grasp term too) and the standard error of that mean; then per executed push the
    mean Eq. 1 term and, with ``push_env.grasp_gain``, the mean gain of the OOI's grasp value (the layer below's
    term before its weight), the share of pushes after which the OOI is graspable at ``GRASPABLE`` that was not
    before, and the share after which it no longer is."""
    tries = 1 + policy.samples
    projection = WallProjection(env)  # its perturbations seeded at construction
    choosers: dict[str, Chooser] = {
        f"learned + wall fallback ({policy.samples} draws)": lambda e, o: policy.plan(e._scene, e.ooi),
        "learned, deterministic": lambda e, o: deterministic(policy, e),
        "learned, projected clear of the walls (as trained)": lambda e, o: projection.project(deterministic(policy, e)),
        f"learned critic's best of {CRITIC_DRAWS} random draws clear of the walls": critic_best(
            policy, np.random.default_rng(1)
        ),
    }
    labels = {
        "random": "random",
        "random_feasible": f"random, first of {tries} clear of the walls",
        "random_near": f"random, clear of the walls, starting within {NEAR_RADIUS} of the OOI",
        "fsp": "FSP",
    }
    for name, choose in baseline_choosers(env, tries).items():
        choosers[labels[name]] = choose
    rows = []
    for name, choose in choosers.items():
        result = push_rewards(env, choose, episodes)
        reward, done = np.asarray(result["reward"]), np.asarray(result["executed"])
        before, after = np.asarray(result["value_before"])[done], np.asarray(result["value_after"])[done]
        rows.append(
            {
                "policy": name,
                "heaps": episodes,
                "pushes": len(reward),
                "executed": float(np.mean(result["executed"])),
                "reward_per_push": float(reward.mean()),
                "stderr": float(reward.std(ddof=1) / math.sqrt(len(reward))) if len(reward) > 1 else math.nan,
                "eq1_per_executed": float(np.mean(np.asarray(result["eq1"])[done])) if done.any() else math.nan,
                "grasp_gain_per_executed": float(np.mean(after - before)) if done.any() else math.nan,
                "made_graspable": float(np.mean((before < GRASPABLE) & (after >= GRASPABLE)))
                if done.any()
                else math.nan,
                "made_ungraspable": float(np.mean((before >= GRASPABLE) & (after < GRASPABLE)))
                if done.any()
                else math.nan,
            }
        )
    return pd.DataFrame(rows)
