"""Can the push critic's architecture predict the push reward from the data a short run has? A maintainer's check.

    python scripts/push_reward_fit.py --pushes 1500 --workers 2 --data outputs/push_reward_fit.npz

Collects random pushes that clear the bin walls (``push_eval.random_feasible``, 17 tries) on training heaps of
``mssearch/Push-v0``, then fits the encoder + one critic head (mssearch/policies/learned/networks.py) to the
one-step reward
(paper Eq. 1) by regression on 80% of the executed pushes, with and without the D4 augmentation of
``sac.symmetry`` (mssearch/rl/common/symmetry.py), and prints the held-out R^2 and correlation, and the mean reward of
the held-out pushes that the fit ranks in its top fifth beside the mean of all, every 10 epochs. An existing
``--data`` file is reused (delete it to collect again). The numbers behind ``sac.symmetry`` are in
docs/push_training/README.md.
"""

from __future__ import annotations

import argparse
from multiprocessing import Pool
from pathlib import Path

import numpy as np
import torch


def collect(args: tuple[int, int]) -> dict[str, np.ndarray]:
    """``count`` random clear pushes from worker ``part``: observation, action, reward, executed."""
    from mssearch.rl.push.env import make_push_env
    from mssearch.rl.push.evaluation import random_feasible

    part, count = args
    env, rng = make_push_env(), np.random.default_rng(100 + part)
    rows: dict[str, list] = {"observation": [], "action": [], "reward": [], "executed": []}
    observation, _ = env.reset(seed=1000 + part)
    while len(rows["reward"]) < count:
        action = random_feasible(env, rng, 17)
        following, reward, terminated, truncated, info = env.step(action)
        for key, value in zip(rows, (observation, action, reward, info["executed"])):
            rows[key].append(value)
        observation = env.reset()[0] if terminated or truncated else following
    env.close()
    return {key: np.asarray(value) for key, value in rows.items()}


def fit(data: dict[str, np.ndarray], symmetry: bool, epochs: int) -> None:
    from mssearch.policies.learned.networks import CriticHead, Encoder
    from mssearch.rl.common.symmetry import ELEMENTS, transform_actions, transform_images

    torch.manual_seed(0)
    keep = data["executed"].astype(bool)
    images = torch.from_numpy(data["observation"][keep].astype(np.float32))
    actions = torch.from_numpy(data["action"][keep].astype(np.float32))
    rewards = torch.from_numpy(data["reward"][keep].astype(np.float32))
    order = np.random.default_rng(0).permutation(len(rewards))
    test, train = order[: len(order) // 5], order[len(order) // 5 :]
    encoder, head = Encoder(1), CriticHead()
    optimizer = torch.optim.Adam([*encoder.parameters(), *head.parameters()], 3e-4, weight_decay=1e-4)
    for epoch in range(1, epochs + 1):
        for start in range(0, len(train), 128):
            index = train[np.random.default_rng([epoch, start]).permutation(len(train))][:128]
            x, a = images[index], actions[index]
            if symmetry:
                elements = torch.randint(0, ELEMENTS, (len(index),))
                x, a = transform_images(x, elements), transform_actions(a, elements)
            loss = torch.nn.functional.mse_loss(head(encoder(x), a)[:, 0], rewards[index])
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
        if epoch % 10 == 0:
            with torch.no_grad():
                predicted, truth = head(encoder(images[test]), actions[test])[:, 0].numpy(), rewards[test].numpy()
            r2 = 1.0 - float(((predicted - truth) ** 2).mean() / truth.var())
            top = float(truth[predicted >= np.quantile(predicted, 0.8)].mean())
            print(
                f"symmetry={symmetry} epoch {epoch}: held-out R^2 {r2:+.3f}, correlation "
                f"{np.corrcoef(predicted, truth)[0, 1]:+.3f}, top fifth {top:+.3f} cm vs all {truth.mean():+.3f} cm"
            )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--pushes", type=int, default=1500, help="pushes per worker")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--epochs", type=int, default=60)
    parser.add_argument("--data", type=Path, default=Path("outputs/push_reward_fit.npz"))
    args = parser.parse_args()
    if not args.data.exists():
        with Pool(args.workers) as pool:
            parts = pool.map(collect, [(part, args.pushes) for part in range(args.workers)])
        args.data.parent.mkdir(parents=True, exist_ok=True)
        np.savez(args.data, **{key: np.concatenate([part[key] for part in parts]) for key in parts[0]})
    data = dict(np.load(args.data))
    print(f"{len(data['reward'])} pushes, {int(data['executed'].sum())} executed")
    for symmetry in (False, True):
        fit(data, symmetry, args.epochs)


if __name__ == "__main__":
    main()
