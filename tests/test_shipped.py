"""The policies shipped in the package: present, matching their recorded hashes, loadable, and used by default."""

from __future__ import annotations

import pytest

from mssearch.cli import experiment_for
from mssearch.eval.rollout import run_episode
from mssearch.policies.grasp import AntipodalGraspPlanner
from mssearch.policies.hierarchy import PairSelectionPolicy
from mssearch.policies.learned import checkpoints as shipped
from mssearch.policies.learned.asp import LearnedAsp
from mssearch.policies.learned.grasp import LearnedGraspPolicy
from mssearch.policies.learned.push import LearnedPushPolicy
from mssearch.policies.learned.selection import LearnedSelection
from mssearch.policies.setups import make_policy
from mssearch.sim.factory import make_world
from tests.conftest import assert_stop_is_consistent


def test_every_shipped_checkpoint_matches_its_manifest_and_has_a_card() -> None:
    manifest = shipped.manifest()
    assert set(manifest) == {shipped.PUSH_FILE, shipped.ASP_FILE, shipped.GRASP_FILE, shipped.SELECTION_FILE}
    for name, entry in manifest.items():
        path = shipped.SHIPPED / name
        assert shipped.sha256(path) == entry["sha256"] and path.stat().st_size == entry["bytes"]
        card = (shipped.SHIPPED / entry["card"]).read_text()
        assert entry["sha256"] in card and "mssearch train" in card
        assert path.stat().st_size < 5_000_000  # inference weights only, no optimizer or replay buffer


def test_shipped_policies_load_and_are_the_defaults() -> None:
    policy = make_policy(experiment_for(["setup='4'"]).setup)
    assert isinstance(policy.push_policy, LearnedPushPolicy) and isinstance(policy.asp, LearnedAsp)
    assert make_policy(experiment_for(["setup='2'"]).setup).push_policy.meta["frames"] > 0
    # The grasp network is every setup's default grasp, with the reach check; the analytic planner on request.
    learned = make_policy(experiment_for(["setup='2'"]).setup).grasp_policy
    assert isinstance(learned, LearnedGraspPolicy) and learned.meta["candidates"] > 10_000 and learned.planned == 3
    assert learned.reach == 8 and learned.tilted > 0  # the shipped network takes the approach
    analytic = make_policy(experiment_for(["setup='1'", "grasp=analytic"]).setup).grasp_policy
    assert isinstance(analytic, AntipodalGraspPlanner)
    # Setup 5: the learned selection over all objects, with the learned grasp and push.
    five = make_policy(experiment_for(["setup='5'"]).setup)
    assert isinstance(five, PairSelectionPolicy) and isinstance(five.scorer, LearnedSelection)
    assert isinstance(five.grasp_policy, LearnedGraspPolicy) and isinstance(five.push_policy, LearnedPushPolicy)


@pytest.mark.parametrize("setup", ["1", "2", "3", "4", "5"])
def test_one_episode_of_each_setup_with_the_shipped_policies(setup: str) -> None:
    cfg = experiment_for([f"setup='{setup}'", "heap=5", "command=eval"])
    world = make_world(cfg.world)
    try:
        result = run_episode(world, make_policy(cfg.setup), 1_000_000, 5, int(setup), 5, cfg.world.min_target_pixels)
    finally:
        world.close()
    record = result.record
    assert record.setup == int(setup)
    assert_stop_is_consistent(record, 5)
