"""A contact sheet of what a push policy does to its target's graspability, on validation heaps of the push env.

    python scripts/push_contact_sheet.py OUT.png [--heaps 40] [--rows 6] [push.checkpoint=PATH] [overrides]

Runs the learned push plug-in (with its wall fallback, as the hierarchy runs it) on the first ``--heaps`` validation
heaps of ``mssearch/Push-v0`` with ``push_env.grasp_gain`` on (the OOI's grasp value V, the shipped grasp network's
best executable P(lift), before and after every push), and draws the ``--rows`` pushes that raised V most and the
``--rows`` that lowered it most: the camera's image before and after each push, cropped around the OOI, with the
push's arrow, V before and after and Eq. 1's term. It shows whether the pushes that pay under the grasp-value term
are the ones it was meant for (a box stood up or tipped, a target slid out of a corner or from between its
neighbours). Writes ``OUT.png`` and ``OUT.csv`` (every push: heap, step, V before and after, Eq. 1).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from mssearch.cli import experiment_for  # noqa: E402
from mssearch.policies.learned.push import FALLBACK_SAMPLES, LearnedPushPolicy  # noqa: E402
from mssearch.rl.push.env import make_push_env  # noqa: E402
from mssearch.seeds import Split, split_seeds  # noqa: E402

HALF = 60  # px either side of the OOI in the 320x240 image


def _crop(image: np.ndarray, centre: tuple[float, float]) -> np.ndarray:
    u, v = int(round(centre[0])), int(round(centre[1]))
    padded = np.pad(image, ((HALF, HALF), (HALF, HALF), (0, 0)), constant_values=255)
    return padded[v : v + 2 * HALF, u : u + 2 * HALF]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", type=Path)
    parser.add_argument("--heaps", type=int, default=40)
    parser.add_argument("--rows", type=int, default=6)
    args, overrides = parser.parse_known_args()  # the rest are Hydra overrides (argparse cannot interleave them)
    spec = experiment_for(["command=train_push", "setup='2'", "push_env.grasp_gain=1", *overrides])
    if spec.setup.push.checkpoint is None:
        raise SystemExit("push_contact_sheet: give push.checkpoint=PATH (this installation ships no push policy)")
    policy = LearnedPushPolicy(
        spec.setup.push.checkpoint, spec.setup.section("fsp").distance, spec.world.cell.transit_height, FALLBACK_SAMPLES
    )
    env = make_push_env(spec)
    rows, frames = [], {}
    try:
        for heap, scene_seed in enumerate(split_seeds(Split.validation, args.heaps)):
            _, info = env.reset(seed=heap, options={"scene_seed": scene_seed})
            value, done, step = float(info["grasp_value"]), False, 0
            while not done:
                scene, centre = env._scene, env._centre
                before = env.world.render().rgb
                plan = policy.plan(scene, env.ooi)
                if plan is None:
                    _, _, terminated, truncated, info = env.step_push(None)
                else:
                    _, _, terminated, truncated, info = env.step_push(np.asarray(plan.start), plan.direction, plan.yaw)
                done = terminated or truncated
                if info["executed"]:
                    after = env.world.render().rgb
                    mask = env._scene.masks.get(env.ooi)
                    rows.append(
                        {
                            "heap": heap,
                            "scene_seed": scene_seed,
                            "step": step,
                            "before": value,
                            "after": float(info["grasp_value"]),
                            "eq1": float(info["eq1"]),
                            "seen_after": bool(mask is not None and mask.any()),
                        }
                    )
                    frames[(heap, step)] = (_crop(before, centre), _crop(after, centre), centre, plan)
                value = float(info["grasp_value"])
                step += 1
    finally:
        env.close()
    table = pd.DataFrame(rows)
    table["gain"] = table["after"] - table["before"]
    table.to_csv(args.out.with_suffix(".csv"), index=False)
    chosen = pd.concat([table.nlargest(args.rows, "gain"), table.nsmallest(args.rows, "gain")])
    pairs = (len(chosen) + 1) // 2  # two pushes a row: before and after, twice
    figure, axes = plt.subplots(pairs, 4, figsize=(9, 2.4 * pairs), squeeze=False)
    for index, (_, push) in enumerate(chosen.iterrows()):
        row = axes[index % pairs, 2 * (index // pairs) : 2 * (index // pairs) + 2]
        first, second, centre, plan = frames[(int(push["heap"]), int(push["step"]))]
        for axis, image in zip(row, (first, second)):
            axis.imshow(image)
            axis.plot(HALF, HALF, marker="+", color="cyan", markersize=10, mew=2)  # the OOI's centre before the push
        if plan is not None:  # the push's image start and end pixels, in the crop's frame
            (u0, v0), (u1, v1) = plan.start_uv, plan.end_uv
            u, v = u0 - round(centre[0]) + HALF, v0 - round(centre[1]) + HALF
            row[0].arrow(u, v, u1 - u0, v1 - v0, color="red", width=1.5, length_includes_head=True)
        row[0].set_title(f"heap {int(push['heap'])} push {int(push['step']) + 1}: V {push['before']:.2f}", fontsize=8)
        row[1].set_title(f"after: V {push['after']:.2f}, Eq. 1 {push['eq1']:+.2f} cm", fontsize=8)
    for axis in axes.flat:
        axis.set_axis_off()
    figure.suptitle(
        f"Left: the {args.rows} pushes that raised the OOI's grasp value V most; right: the {args.rows} that lowered "
        "it most (+: the OOI)",
        fontsize=9,
    )
    figure.tight_layout()
    figure.savefig(args.out, dpi=110)
    print(table.describe().to_string())


if __name__ == "__main__":
    main()
