"""Records that reproduce on any machine: network outputs that reach the physics are rounded to a grid.

A different CPU or thread count changes a float32 forward pass in its last bits; perturbing every weight of the
shipped networks by a relative 1e-6 is a far larger change of the same kind, and must leave records unchanged.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from mssearch.cli import experiment_for
from mssearch.eval.rollout import run_episode, timing_free
from mssearch.policies.learned import checkpoints as shipped
from mssearch.policies.learned.numerics import ACTION_GRID, on_grid
from mssearch.policies.setups import make_policy
from mssearch.seeds import Split, split_seeds
from mssearch.sim.factory import make_world


def test_on_grid_rounds_to_multiples_and_absorbs_small_noise() -> None:
    values = np.array([0.30001, -0.99999, 0.123456])
    rounded = on_grid(values, ACTION_GRID)
    assert np.allclose(rounded / ACTION_GRID, np.round(rounded / ACTION_GRID), atol=0)
    assert np.array_equal(on_grid(values + 1e-7, ACTION_GRID), rounded)
    assert np.abs(rounded - values).max() <= ACTION_GRID / 2


def _perturbed(name: str, sections: tuple[str, ...], folder: Path) -> Path:
    """The shipped checkpoint ``name`` with every weight times (1 +- 1e-6), signs drawn at random."""
    payload = torch.load(shipped.SHIPPED / name, map_location="cpu", weights_only=False)
    generator = torch.Generator().manual_seed(0)
    for section in sections:
        for key, value in payload[section].items():
            if value.is_floating_point():
                signs = torch.randint(0, 2, value.shape, generator=generator).to(value.dtype) * 2 - 1
                payload[section][key] = value * (1 + 1e-6 * signs)
    path = folder / name
    torch.save(payload, path)
    return path


def _records(overrides: list[str], seeds: list[int]) -> list[dict]:
    cfg = experiment_for(["command=eval", "heap=10", *overrides])
    world = make_world(cfg.world)
    policy = make_policy(cfg.setup)
    try:
        return [timing_free(run_episode(world, policy, seed, cfg.heap, cfg.setup.id, 6, 50).record) for seed in seeds]
    finally:
        world.close()


@pytest.mark.slow
@pytest.mark.parametrize("setup", ["2", "3", "4"])
def test_perturbing_every_network_weight_by_1e_6_leaves_the_records_unchanged(setup: str, tmp_path: Path) -> None:
    push = _perturbed(shipped.PUSH_FILE, ("encoder", "actor", "critic"), tmp_path)
    asp = _perturbed(shipped.ASP_FILE, ("network",), tmp_path)
    assert shipped.sha256(push) != shipped.sha256(shipped.SHIPPED / shipped.PUSH_FILE)
    seeds = split_seeds(Split.validation, 2)
    original = _records([f"setup='{setup}'"], seeds)
    perturbed = _records([f"setup='{setup}'", f"push.checkpoint={push}", f"asp.checkpoint={asp}"], seeds)
    assert sum(record["n_decisions"] for record in original) >= 6
    assert original == perturbed


@pytest.mark.slow
@pytest.mark.parametrize("setup", ["1", "5"])
def test_perturbing_the_grasp_and_selection_networks_by_1e_6_leaves_the_records_unchanged(
    setup: str, tmp_path: Path
) -> None:
    """The learned grasp (setup 1 with it) and the learned selection over every object (setup 5, with the learned
    grasp and push): the same protocol as above, every network of the setup perturbed."""
    grasp = _perturbed(shipped.GRASP_FILE, ("network",), tmp_path)
    selection = _perturbed(shipped.SELECTION_FILE, ("network",), tmp_path)
    push = _perturbed(shipped.PUSH_FILE, ("encoder", "actor", "critic"), tmp_path)
    assert shipped.sha256(grasp) != shipped.sha256(shipped.SHIPPED / shipped.GRASP_FILE)
    uses = [f"setup='{setup}'", "setup.grasp=learned"]
    seeds = split_seeds(Split.validation, 3)
    original = _records(uses, seeds)
    perturbed = _records(
        [*uses, f"learned_grasp.checkpoint={grasp}", f"selection.checkpoint={selection}", f"push.checkpoint={push}"],
        seeds,
    )
    assert sum(record["n_decisions"] for record in original) >= 6
    assert original == perturbed
