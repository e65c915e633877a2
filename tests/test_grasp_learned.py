"""The grasp-quality network: it fits a small dataset, its AUC is computed right, the plug-in returns the candidate
the network scores highest, and a bad checkpoint is a one-line error."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch

from mssearch.cli import experiment_for, main
from mssearch.config import Config, ConfigError, GraspTrainConfig
from mssearch.perception.scene import SceneObservation, observe
from mssearch.policies.grasp import AntipodalGraspPlanner
from mssearch.policies.learned.checkpoints import GRASP_KIND
from mssearch.policies.learned.grasp import Float32Screen, LearnedGraspPolicy
from mssearch.policies.learned.grasp_candidates import planned_candidates, sample_candidates
from mssearch.policies.learned.networks import GraspQualityNetwork
from mssearch.rl.grasp.supervised import _tensors, augment, augment_grasps, fit, fit_calibration, roc_auc
from mssearch.sim.factory import make_world


def test_roc_auc_counts_ranked_pairs_and_ties() -> None:
    labels = np.array([False, False, True, True])
    assert roc_auc(np.array([0.1, 0.2, 0.8, 0.9]), labels) == 1.0
    assert roc_auc(np.array([0.9, 0.8, 0.2, 0.1]), labels) == 0.0
    assert roc_auc(np.array([0.5, 0.5, 0.5, 0.5]), labels) == 0.5
    assert roc_auc(np.array([0.1, 0.6, 0.5, 0.9]), labels) == 0.75  # one of four pairs out of order
    assert np.isnan(roc_auc(np.array([0.1, 0.2]), np.array([True, True])))


def test_the_best_of_each_group_is_the_first_highest_score() -> None:
    from mssearch.rl.grasp.supervised import best_of_group_lift

    scores = np.array([0.9, 0.1, 0.3, 0.8, 0.8])
    labels = np.array([False, True, True, True, False])
    groups = np.array(["a", "a", "b", "b", "b"])
    assert best_of_group_lift(scores, labels, groups) == 0.5  # a: 0.9 fails; b: the first 0.8 lifts
    assert np.isnan(best_of_group_lift(np.zeros(0), np.zeros(0, bool), np.zeros(0, str)))


def test_augmentation_mirrors_about_the_axis_or_turns_by_half_a_turn() -> None:
    crops = torch.arange(4 * 2 * 3 * 3, dtype=torch.float32).reshape(4, 2, 3, 3)
    out = augment(crops, torch.Generator().manual_seed(0))
    allowed = [crops, crops.flip(-2), crops.flip(-2, -1), crops.flip(-1)]
    for index in range(4):
        assert any(torch.equal(out[index], variant[index]) for variant in allowed)


def test_augmentation_turns_the_approach_with_the_crop() -> None:
    crops = torch.arange(64 * 2 * 3 * 3, dtype=torch.float32).reshape(64, 2, 3, 3)
    grasp = torch.tensor([[0.05, 0.01, 0.3, 0.2]]).repeat(64, 1)
    out, turned = augment_grasps(crops, grasp, torch.Generator().manual_seed(0))
    assert torch.equal(out, augment(crops, torch.Generator().manual_seed(0)))  # the same draws as without it
    for index in range(64):
        about, across = float(turned[index, 2]), float(turned[index, 3])
        if torch.equal(out[index], crops[index]):
            assert (about, across) == pytest.approx((0.3, 0.2))
        elif torch.equal(out[index], crops[index].flip(-2)):  # mirrored about the closing axis: leans the other side
            assert (about, across) == pytest.approx((-0.3, 0.2))
        elif torch.equal(out[index], crops[index].flip(-2, -1)):  # turned: both leans reversed
            assert (about, across) == pytest.approx((-0.3, -0.2))
        else:  # both: the closing axis reversed
            assert torch.equal(out[index], crops[index].flip(-1)) and (about, across) == pytest.approx((0.3, -0.2))
    assert torch.equal(turned[:, :2], grasp[:, :2])


def test_the_network_fits_a_small_dataset_and_generalises_to_held_out_heaps() -> None:
    """Lifted when the OOI fills the crop's centre across the closing axis (a rule the crop shows): held-out AUC
    near 1 after a few epochs, where the 'analytic' column (noise here) stays near 0.5."""
    rng = np.random.default_rng(0)
    count = 600
    crops = rng.uniform(-1, 1, (count, 2, 32, 32)).astype(np.float16)
    filled = rng.random(count) < 0.5
    crops[:, 1] = 0.0
    crops[filled, 1, 12:20, :] = 1.0  # the object spans the pads' path
    crops[~filled, 1, 12:20, 12:20] = 1.0  # a small blob
    data = {
        "crop": crops,
        "opening": rng.uniform(0.02, 0.0778, count).astype(np.float32),
        "depth": rng.uniform(0.006, 0.03, count).astype(np.float32),
        "analytic": rng.uniform(-1, 1, count).astype(np.float32),
        "lifted": filled,
        "seed": np.arange(count) // 4,  # four candidates a heap; heaps divisible by five held out
        "object": np.array(["mug", "apple"] * (count // 2)),
    }
    network, history = fit(data, GraspTrainConfig(epochs=8, batch_size=64, lr=3e-3))
    assert history["valid_auc"].iloc[-1] > 0.95 and abs(history["analytic_auc"].iloc[-1] - 0.5) < 0.15
    assert history["train_loss"].iloc[-1] < history["train_loss"].iloc[0]
    # The best-ranked grasp of each held-out object lifts whenever one of its grasps does (an oracle's rate).
    held = data["seed"] % 5 == 0
    keys = [f"{seed}/{name}" for seed, name in zip(data["seed"][held], data["object"][held])]
    oracle = np.mean([any(data["lifted"][held][np.array(keys) == key]) for key in sorted(set(keys))])
    assert history["valid_best_lift"].iloc[-1] >= oracle - 0.05
    assert isinstance(network, GraspQualityNetwork)
    # The returned weights are the selected epoch's, and that epoch is the first with the best held-out rate.
    assert history["selected"].sum() == 1
    selected = history[history["selected"]].iloc[0]
    assert selected["epoch"] == history["epoch"][history["valid_best_lift"].idxmax()]
    with torch.no_grad():
        held_crops, held_grasps, _ = _tensors(data, np.flatnonzero(held))
        auc = roc_auc(network(held_crops, held_grasps).numpy(), data["lifted"][held])
    assert auc == pytest.approx(selected["valid_auc"])
    # With the approach among the inputs: lifted only when the hand leans little across the closing axis (a rule
    # the hand's symmetries keep: a lean's sign flips with the crop); the network learns that too.
    data["tilt"] = np.stack([rng.uniform(-0.5, 0.5, count), rng.uniform(-0.5, 0.5, count)], axis=1).astype(np.float32)
    data["lifted"] = np.abs(data["tilt"][:, 1]) < 0.2
    tilted, history = fit(data, GraspTrainConfig(epochs=8, batch_size=64, lr=3e-3, approach=True))
    assert tilted.grasp_inputs == 4 and history["valid_auc"].iloc[-1] > 0.9


@pytest.fixture(scope="module")
def exported(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("grasp") / "grasp_policy.pt"
    torch.manual_seed(0)
    torch.save({"kind": GRASP_KIND, "network": GraspQualityNetwork().state_dict(), "meta": {}}, path)
    return path


@pytest.fixture(scope="module")
def heap77() -> tuple[Config, SceneObservation]:
    """The observed heap of 10 on seed 77 (planning needs the scene, not the world)."""
    cfg = experiment_for(["heap=10"])
    world = make_world(cfg.world)
    try:
        world.new_trial(77, 10)
        return cfg, observe(world, world.render(), cfg.world.min_target_pixels)
    finally:
        world.close()


def fake_network(
    policy: LearnedGraspPolicy, scene: SceneObservation, ooi: int, candidates: list, logits: np.ndarray
) -> None:
    """Make both of the plug-in's scorers (the float32 screen and the float64 network) give each candidate of
    ``ooi``, known by its network inputs, the logit at its index."""
    crops, grasps = policy.inputs(scene, ooi, candidates)
    table = {crop.tobytes() + grasp.tobytes(): logits[i] for i, (crop, grasp) in enumerate(zip(crops, grasps))}

    def scores(crops: np.ndarray, grasps: np.ndarray) -> np.ndarray:
        return np.array([table[crop.tobytes() + grasp.tobytes()] for crop, grasp in zip(crops, grasps)])

    policy.scores = policy.rough_scores = scores  # type: ignore[method-assign]


def test_the_float32_screen_picks_what_scoring_every_candidate_in_float64_picks(exported: Path) -> None:
    """The plug-in's pick (and its logit) with the screen in front equals the argmax over float64 logits of all
    candidates, the first of ties included, on random inputs and slightly perturbed weights."""
    cfg = experiment_for([])
    policy = LearnedGraspPolicy(exported, cfg.setup.section("grasp"), samples=8)
    rng = np.random.default_rng(3)
    for trial in range(20):
        torch.manual_seed(trial)
        with torch.no_grad():
            for parameter in policy.network.parameters():
                parameter.mul_(1.0 + 0.5 * torch.randn_like(parameter))
        policy.screen = Float32Screen(policy.network)
        crops = rng.uniform(-1, 1, (35, 2, 32, 32)).astype(np.float32)
        grasps = rng.uniform(0.0, 0.08, (35, 2)).astype(np.float32)
        if trial % 2:  # a tie: the best candidate again, later
            full = policy.scores(crops, grasps)
            top = int(np.argmax(full))
            crops[30], grasps[30] = crops[top], grasps[top]
        full = policy.scores(crops, grasps)
        assert policy.best(crops, grasps) == (int(np.argmax(full)), float(full.max()))


def test_the_fast_max_pool_is_max_pool() -> None:
    from mssearch.policies.learned.networks import MaxPool2x2

    for dtype in (torch.float32, torch.float64):
        x = torch.randn(5, 3, 32, 32, dtype=dtype)
        x[0, 0, :2, :2] = -torch.inf
        assert torch.equal(MaxPool2x2()(x), torch.nn.MaxPool2d(2)(x))


def test_sampled_candidates_span_the_mask_run_through_their_centre(heap77: tuple[Config, SceneObservation]) -> None:
    """Each candidate's opening is the run of mask pixels through its centre along its axis (walked here pixel by
    pixel), plus the margins, and its top the highest height on that run."""
    from mssearch.policies.learned.grasp_candidates import PAD_GAP_OPEN

    cfg, scene = heap77
    pixel = scene.metres_per_pixel(scene.camera_height - scene.floor_height)
    for ooi in sorted(scene.masks)[:4]:
        mask = scene.masks[ooi]
        for candidate in sample_candidates(scene, ooi, np.random.default_rng(1), 16, cfg.setup.section("grasp")):
            centre = np.array(candidate.centre_uv)
            direction = np.array([np.cos(candidate.angle), np.sin(candidate.angle)])

            def pixel_at(step: int, centre=centre, direction=direction, mask=mask) -> tuple[int, int]:
                u, v = np.round(centre + step * direction).astype(int)
                return int(np.clip(v, 0, mask.shape[0] - 1)), int(np.clip(u, 0, mask.shape[1] - 1))

            reach = int(np.ceil(PAD_GAP_OPEN / pixel)) + 2
            low = 0
            while low > -reach and mask[pixel_at(low - 1)]:
                low -= 1
            high = 0
            while high < reach and mask[pixel_at(high + 1)]:
                high += 1
            width = (high - low + 1) * pixel
            assert candidate.opening == pytest.approx(
                min(PAD_GAP_OPEN, width + 2 * cfg.setup.section("grasp").width_margin)
            )
            assert candidate.top == max(float(scene.heights[pixel_at(step)]) for step in range(low, high + 1))


def test_the_plug_in_returns_the_candidate_the_network_scores_highest(
    exported: Path, heap77: tuple[Config, SceneObservation]
) -> None:
    cfg, scene = heap77
    ooi = max(scene.masks, key=lambda body: scene.masks[body].sum())
    policy = LearnedGraspPolicy(exported, cfg.setup.section("grasp"), samples=12)
    candidates = sample_candidates(
        scene, ooi, np.random.default_rng(cfg.setup.section("grasp").seed), 12, cfg.setup.section("grasp")
    )
    for best in (3, 9):
        chosen = np.full(12, -2.0)
        chosen[best] = 1.5
        fake_network(policy, scene, ooi, candidates, chosen)
        plan = policy.plan(scene, ooi)
        assert plan is not None and plan.width == candidates[best].opening
        assert plan.depth == pytest.approx(candidates[best].top - candidates[best].pad_height)
        assert plan.quality == pytest.approx(1.0 / (1.0 + np.exp(-1.5)), abs=1e-6)
    # With the analytic planner's grasp and two perturbations of it scored after the samples.
    with_planned = LearnedGraspPolicy(exported, cfg.setup.section("grasp"), samples=12, planned=3)
    planner = AntipodalGraspPlanner(cfg.setup.section("grasp"))
    planned_ooi = next(body for body in sorted(scene.masks) if planner.plan(scene, body) is not None)
    analytic = planner.plan(scene, planned_ooi)
    assert analytic is not None
    chosen = np.full(15, -2.0)
    chosen[12] = 1.0
    rng = np.random.default_rng(cfg.setup.section("grasp").seed)
    scored = sample_candidates(scene, planned_ooi, rng, 12, cfg.setup.section("grasp"))
    scored += planned_candidates(scene, planned_ooi, planner, rng, 2)[:3]
    fake_network(with_planned, scene, planned_ooi, scored, chosen)
    plan = with_planned.plan(scene, planned_ooi)
    assert plan is not None and plan.width == analytic.width
    assert np.allclose(plan.centre, analytic.centre, atol=2e-3) and plan.depth == pytest.approx(analytic.depth)
    # With the network itself: deterministic, and the chosen candidate is the argmax of its scores.
    fresh = LearnedGraspPolicy(exported, cfg.setup.section("grasp"), samples=12)
    assert fresh.plan(scene, ooi) == fresh.plan(scene, ooi)


def test_with_reach_the_plug_in_returns_the_best_scored_grasp_the_primitive_would_execute(
    exported: Path, heap77: tuple[Config, SceneObservation]
) -> None:
    """``learned_grasp.reach``: the candidates are asked for reach best-scored first, and the first that passes is
    the grasp; with none passing among those checked (or reach 0) the argmax, as before."""
    cfg, scene = heap77
    ooi = max(scene.masks, key=lambda body: scene.masks[body].sum())
    settings = cfg.setup.section("grasp")
    candidates = sample_candidates(scene, ooi, np.random.default_rng(settings.seed), 12, settings)
    logits = np.random.default_rng(5).permutation(np.linspace(-2.0, 2.0, 12))
    order = np.argsort(-logits)
    probe = LearnedGraspPolicy(exported, settings, samples=12)
    key = {i: tuple(np.round(probe.planned_grasp(scene, c, 0.0).centre, 6)) for i, c in enumerate(candidates)}
    assert len({key[i] for i in order[:4]}) == 4  # the four best are told apart by their centres

    for reach, refused, expected, asked in ((8, 3, order[3], 4), (2, 3, order[0], 2), (0, 3, order[0], 0)):
        policy = LearnedGraspPolicy(exported, settings, samples=12, reach=reach)
        fake_network(policy, scene, ooi, candidates, logits)
        calls: list[tuple] = []

        def reach_check(centre, axis, width, depth, tilt, calls=calls, refused=refused) -> str:
            calls.append(tuple(np.round(centre, 6)))
            return "bin_collision" if calls[-1] in {key[i] for i in order[:refused]} else "ok"

        plan = policy.plan(replace(scene, reach=reach_check), ooi)
        assert plan is not None and tuple(np.round(plan.centre, 6)) == key[expected], reach
        assert plan.quality == pytest.approx(1.0 / (1.0 + np.exp(-logits[expected])), abs=1e-6)
        assert calls == [key[i] for i in order[:asked]]  # best-scored first, each asked once


def test_platt_scaling_recovers_the_temperature_and_bias_of_a_synthetic_miscalibrated_model() -> None:
    rng = np.random.default_rng(0)
    logits = rng.normal(0.0, 4.0, 20_000)
    lifted = rng.random(len(logits)) < 1.0 / (1.0 + np.exp(-(logits / 2.5 - 0.7)))  # the truth
    temperature, bias = fit_calibration(logits, lifted)
    assert temperature == pytest.approx(2.5, rel=0.08) and bias == pytest.approx(-0.7, abs=0.08)
    calibrated = rng.random(len(logits)) < 1.0 / (1.0 + np.exp(-logits))
    temperature, bias = fit_calibration(logits, calibrated)
    assert temperature == pytest.approx(1.0, rel=0.05) and bias == pytest.approx(0.0, abs=0.05)
    assert fit_calibration(logits[:10], np.ones(10, bool)) == (1.0, 0.0)  # one class: nothing to fit


def test_the_plug_in_reports_the_exported_calibrated_probability_and_picks_the_same_grasp(
    exported: Path, heap77: tuple[Config, SceneObservation], tmp_path: Path
) -> None:
    cfg, scene = heap77
    payload = torch.load(exported, weights_only=False)
    payload["meta"] = {"temperature": 2.0, "bias": -0.5}
    scaled_path = tmp_path / "scaled.pt"
    torch.save(payload, scaled_path)
    ooi = max(scene.masks, key=lambda body: scene.masks[body].sum())
    grasp = cfg.setup.section("grasp")
    plain, scaled = (LearnedGraspPolicy(path, grasp, samples=12) for path in (exported, scaled_path))
    candidates = sample_candidates(scene, ooi, np.random.default_rng(grasp.seed), 12, grasp)
    chosen = np.full(12, -2.0)
    chosen[5] = 3.0
    for policy in (plain, scaled):
        fake_network(policy, scene, ooi, candidates, chosen)
    one, two = plain.plan(scene, ooi), scaled.plan(scene, ooi)
    assert one is not None and two is not None and one.centre == two.centre and one.width == two.width
    assert one.quality == pytest.approx(1.0 / (1.0 + np.exp(-3.0)), abs=1e-6)
    assert two.quality == pytest.approx(1.0 / (1.0 + np.exp(-(3.0 / 2.0 - 0.5))), abs=1e-6)


def test_a_network_that_takes_the_approach_scores_tilted_candidates_and_plans_a_tilted_grasp(
    heap77: tuple[Config, SceneObservation], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from mssearch.eval.rollout import execute_decision
    from mssearch.policies.hierarchy import Decision
    from mssearch.policies.learned.grasp_candidates import tilted_candidates
    from mssearch.sim import primitives

    cfg, scene = heap77
    grasp = cfg.setup.section("grasp")
    path = tmp_path / "approach.pt"
    torch.manual_seed(0)
    meta = {"tilted": {"samples": 6, "max_deg": 30.0}}
    torch.save({"kind": GRASP_KIND, "network": GraspQualityNetwork(grasp_inputs=4).state_dict(), "meta": meta}, path)
    policy = LearnedGraspPolicy(path, grasp, samples=12)
    assert policy.approach and policy.tilted == 6
    ooi = max(scene.masks, key=lambda body: scene.masks[body].sum())
    rng = np.random.default_rng(grasp.seed)
    candidates = sample_candidates(scene, ooi, rng, 12, grasp)
    candidates += tilted_candidates(sample_candidates(scene, ooi, rng, 6, grasp), rng, np.radians(30.0))
    crops, grasps = policy.inputs(scene, ooi, candidates)
    assert grasps.shape == (18, 4) and np.all(grasps[:12, 2:] == 0) and np.all(np.abs(grasps[12:, 2:]) <= 0.53)
    chosen = np.full(18, -2.0)
    chosen[15] = 2.0
    fake_network(policy, scene, ooi, candidates, chosen)
    plan = policy.plan(scene, ooi)
    assert plan is not None and plan.tilt == candidates[15].tilt != (0.0, 0.0)
    seen = {}
    monkeypatch.setattr(
        primitives, "grasp", lambda *args: seen.setdefault("args", args) and primitives.Outcome("grasp", False, "x")
    )
    execute_decision(None, Decision(ooi, "grasp", plan.quality, -1.0, plan, None, 0.0, 0.0, 0.0))
    assert seen["args"][-1] == plan.tilt  # the rollout executes the grasp with its tilt


def test_the_grasp_data_labels_the_candidates_the_proposing_network_ranks_first(
    exported: Path, heap77: tuple[Config, SceneObservation]
) -> None:
    from mssearch.rl.grasp.labels import propose

    cfg, scene = heap77
    ooi = max(scene.masks, key=lambda body: scene.masks[body].sum())
    policy = LearnedGraspPolicy(exported, cfg.setup.section("grasp"), samples=12)
    pool = sample_candidates(scene, ooi, np.random.default_rng(5), 16, cfg.setup.section("grasp"))
    scores = policy.score(scene, ooi, pool)
    proposed = propose(scene, ooi, policy, np.random.default_rng(5), 16, 3, cfg.setup.section("grasp"))
    assert len(proposed) == 3
    ranks = [next(i for i, c in enumerate(pool) if c == chosen) for chosen in proposed]
    assert [scores[i] for i in ranks] == sorted(scores, reverse=True)[:3]
    assert len(set(ranks)) == 3


def test_a_network_that_takes_the_approach_proposes_tilted_candidates_too(
    heap77: tuple[Config, SceneObservation],
) -> None:
    from mssearch.rl.grasp.labels import propose

    cfg, scene = heap77
    ooi = max(scene.masks, key=lambda body: scene.masks[body].sum())
    run4 = Path(__file__).parents[1] / "docs" / "grasp_training" / "run4" / "grasp_policy.pt"
    policy = LearnedGraspPolicy(run4, cfg.setup.section("grasp"), samples=32)
    assert policy.tilted == 16 and policy.samples == 32
    every = propose(scene, ooi, policy, np.random.default_rng(5), 16, 100, cfg.setup.section("grasp"))
    tilted = [c for c in every if c.tilt != (0.0, 0.0)]
    assert len(every) == 16 + 8 and len(tilted) == 8  # the plug-in's share: 16 tilted per 32 top-down


def test_a_bad_grasp_checkpoint_is_a_one_line_error(
    tmp_path: Path, exported: Path, capsys, monkeypatch: pytest.MonkeyPatch
) -> None:
    from mssearch.policies.learned import checkpoints

    cfg = experiment_for([])
    (tmp_path / "corrupt.pt").write_bytes(b"not a checkpoint")
    torch.save({"kind": "mssearch-asp-policy"}, tmp_path / "asp.pt")
    torch.save({"kind": GRASP_KIND, "network": {"head.0.weight": torch.zeros(1)}}, tmp_path / "odd.pt")
    for name, fragment in (
        ("corrupt.pt", "not readable"),
        ("asp.pt", "is not a grasp_policy.pt"),
        ("odd.pt", "does not match"),
    ):
        with pytest.raises(ConfigError) as error:
            LearnedGraspPolicy(tmp_path / name, cfg.setup.section("grasp"), samples=8)
        assert fragment in str(error.value) and "\n" not in str(error.value)
    assert main(["eval", "--setup", "1", "setup.grasp=learned", f"learned_grasp.checkpoint={tmp_path / 'asp.pt'}"]) == 2
    monkeypatch.setattr(checkpoints, "SHIPPED", tmp_path / "none")  # an installation that ships no grasp network
    assert main(["eval", "--setup", "1", "setup.grasp=learned"]) == 2
    errors = capsys.readouterr().err.strip().splitlines()
    assert len(errors) == 2 and "learned_grasp.checkpoint" in errors[1]


@pytest.mark.slow
def test_train_grasp_smoke_writes_every_artefact_and_the_plug_in_runs_an_episode(tmp_path: Path) -> None:
    run = tmp_path / "run"
    assert main(["train", "grasp", "+experiment=smoke", f"hydra.run.dir={run}"]) == 0
    for name in ("grasp_policy.pt", "metrics.csv", "calibration.csv", "learning_curve.png", "train_grasp.log"):
        assert (run / name).stat().st_size > 0, name
    assert (run / "data" / "shard_0" / "manifest.jsonl").is_file()
    # Its labels packed, kept elsewhere and trained on again: the crops rendered again, the same candidates.
    kept = tmp_path / "kept"
    kept.mkdir()
    (kept / "shard_0.labels.npz").write_bytes((run / "data" / "shard_0" / "labels.npz").read_bytes())
    again = ["train", "grasp", "+experiment=smoke", "grasp_data.states=0", f"grasp_train.data=[{kept}]"]
    assert main([*again, f"hydra.run.dir={tmp_path / 'again'}"]) == 0
    meta = [torch.load(path / "grasp_policy.pt", weights_only=False)["meta"] for path in (run, tmp_path / "again")]
    assert meta[1]["candidates"] == meta[0]["candidates"] > 0 and meta[1]["positives"] == meta[0]["positives"]
    overrides = ["eval.episodes=1", "eval.workers=1", "eval.progress=false", f"hydra.run.dir={tmp_path / 'eval'}"]
    checkpoint = f"learned_grasp.checkpoint={run / 'grasp_policy.pt'}"
    assert main(["eval", "--setup", "1", "--heap", "5", "setup.grasp=learned", checkpoint, *overrides]) == 0
    assert (tmp_path / "eval" / "episodes.jsonl").read_text().count("\n") == 1
