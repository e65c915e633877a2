"""Mean free-space reward per push (paper Eq. 1, cm) of the learned push policy beside its baselines.

    python scripts/push_reward.py [--heaps 50] [push.checkpoint=PATH] [overrides]

On the first ``--heaps`` validation heaps of ``mssearch/Push-v0``, every policy on the same heaps and OOIs
(``mssearch/rl/push/evaluation.py:compare``): the learned plug-in with its wall fallback (``FALLBACK_SAMPLES`` draws),
its deterministic action as trained, random pushes, random pushes clear of the walls, random clear pushes near the
OOI, and the FSP. The shipped push policy unless ``push.checkpoint`` names another.
"""

from __future__ import annotations

import argparse

from mssearch.cli import experiment_for
from mssearch.policies.learned.push import FALLBACK_SAMPLES, LearnedPushPolicy
from mssearch.rl.push.env import make_push_env
from mssearch.rl.push.evaluation import compare


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--heaps", type=int, default=50, help="validation heaps")
    parser.add_argument("overrides", nargs="*", help="Hydra overrides (push_env.*, the world, push.checkpoint)")
    args = parser.parse_args()
    spec = experiment_for(["command=train_push", "setup='2'", *args.overrides])  # setup 2: the learned push
    path = spec.setup.push.checkpoint
    if path is None:
        raise SystemExit("push_reward: give push.checkpoint=PATH (this installation ships no push policy)")
    distance = spec.setup.section("fsp").distance
    policy = LearnedPushPolicy(path, distance, spec.world.cell.transit_height, FALLBACK_SAMPLES)
    env = make_push_env(spec)
    try:
        table = compare(env, policy, args.heaps)
    finally:
        env.close()
    print(table.to_string(index=False, float_format=lambda value: f"{value:.3f}"))


if __name__ == "__main__":
    main()
