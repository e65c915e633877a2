"""Typed configuration schemas, registered in Hydra's ConfigStore.

The YAML presets in ``conf/`` fill these schemas; because the root node is a structured config, an override of
a key that does not exist (``sim.guii=true``) or of the wrong type (``heap=ten``) fails while composing.
Value checks that a type cannot express (a setup outside 1-4, a negative count, a heap the object set cannot
fill) live in :func:`validate`, which raises :class:`ConfigError` with a one-line message.

Units: metres, seconds, kilograms, degrees only where a name says ``_deg``. World frame: z up, origin at the
Panda's base on the table top (z = 0 is the table surface).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import Enum
from typing import Any

from hydra.core.config_store import ConfigStore

from mssearch.seeds import Split


class ConfigError(ValueError):
    """A user's mistake (a setting, a file, a folder); its message is one line naming the bad value and what is
    valid. Wherever it is raised (while composing, inside the Hydra task, in an evaluation worker), the command
    line prints that line and exits 2 (``mssearch/cli.py``)."""


class ObjectSource(str, Enum):
    builtin = "builtin"
    urdf_dir = "urdf_dir"


class AspKind(str, Enum):
    heuristic = "heuristic"
    learned = "learned"


class PushKind(str, Enum):
    fsp = "fsp"
    learned = "learned"


@dataclass
class CameraConfig:
    """A RealSense D435-like depth camera looking straight down at the main bin (paper §VI-A).

    ``fov_v_deg`` 63.9 with 640x480 gives fx = fy ~ 385 px, the D435 depth stream's intrinsics.
    ``position`` is the optical centre in the world frame; ``target`` the point it looks at; ``up`` the world
    direction that points to the top of the image.
    """

    width: int = 640
    height: int = 480
    fov_v_deg: float = 63.9
    near: float = 0.1
    far: float = 2.0
    position: list[float] = field(default_factory=lambda: [0.5, 0.0, 0.62])
    target: list[float] = field(default_factory=lambda: [0.5, 0.0, 0.0])
    up: list[float] = field(default_factory=lambda: [1.0, 0.0, 0.0])


@dataclass
class BinConfig:
    """An open box on the table: ``inner_size`` is the floor's free area (x, y); walls stand around it."""

    center: list[float] = field(default_factory=lambda: [0.5, 0.0])
    inner_size: list[float] = field(default_factory=lambda: [0.40, 0.50])
    wall_height: float = 0.12
    wall_thickness: float = 0.02
    floor_thickness: float = 0.02


@dataclass
class RegionConfig:
    """A marked rectangle on the table (x, y centre and size), drawn in green."""

    center: list[float] = field(default_factory=lambda: [0.35, 0.45])
    size: list[float] = field(default_factory=lambda: [0.20, 0.20])


@dataclass
class SimConfig:
    """The physics world and the motion primitives' settings (see ``shared/notes/pybullet.md``)."""

    gui: bool = False
    time_step: float = 1.0 / 240.0
    settle_solver_iterations: int = 50
    action_solver_iterations: int = 20
    # From the grasp's squeeze to the release (mssearch/sim/primitives.py grasp); see docs/history.md.
    grasp_solver_iterations: int = 100
    settle_max_seconds: float = 5.0
    rest_speed: float = 0.01
    spawn_margin: float = 0.06
    spawn_height: float = 0.06
    spawn_layer_height: float = 0.02
    object_friction: float = 0.8
    finger_friction: float = 1.0
    finger_force: float = 20.0
    # Free-space transit (no contact) and the carry after a proven lift may skip physics (SPEC: Simulation).
    kinematic_transit: bool = True
    kinematic_carry: bool = True
    transit_height: float = 0.32
    push_speed: float = 0.1
    push_height: float = 0.015
    descend_speed: float = 0.1
    lift_speed: float = 0.25
    lift_height: float = 0.15
    # A delivered target is lowered until its lowest point is this far above the drop region before the fingers
    # open; every released object is judged once it has come to rest (at most release_max_seconds after).
    release_clearance: float = 0.01
    release_max_seconds: float = 3.0
    transit_speed: float = 0.5
    approach_clearance: float = 0.01
    ik_every: int = 8
    camera: CameraConfig = field(default_factory=CameraConfig)
    bin: BinConfig = field(default_factory=BinConfig)
    secondary_bin: BinConfig = field(
        default_factory=lambda: BinConfig(center=[0.45, -0.45], inner_size=[0.25, 0.25], wall_height=0.08)
    )
    drop_region: RegionConfig = field(default_factory=RegionConfig)


@dataclass
class ObjectsConfig:
    """Which objects fill the heaps: the built-in YCB-like set, or every subfolder of ``root`` with a URDF.

    ``targets``: the kinds that may be the target. ``None``: of the built-in set, the kinds that some resting pose
    lets the open hand straddle, computed from their shapes (``mssearch/sim/graspability.py``: all but the wood
    block and the master chef can); of a URDF folder, every kind. ``[all]`` every kind; else a list of names."""

    source: ObjectSource = ObjectSource.builtin
    root: str | None = None
    scale: float = 1.0
    mass: float | None = None
    targets: list[str] | None = None


@dataclass
class PerceptionConfig:
    """Stand-ins for the paper's perception: the target is known once this many of its pixels are visible."""

    min_target_pixels: int = 50


@dataclass
class GraspConfig:
    """The analytic antipodal grasp planner (mssearch/policies/grasp.py); lengths in metres."""

    centres: int = 8
    # Up to this many more centres, 8 mm apart, on the parts of a mask narrower than the open hand beside a part too
    # wide for it (a mug's handle beside its 80 mm body, which the deep centres never reach): alone in the bin the
    # mug went from 0 to 6 of 10 drops delivered, the mustard bottle from 7 to 10 (docs/history.md). 0: none.
    thin_centres: int = 8
    thin_spacing: float = 0.008
    angles: int = 10
    friction: float = 0.8
    friction_low: float = 0.5
    perturbations: int = 50
    robust_candidates: int = 2
    centre_noise: float = 0.004
    angle_noise_deg: float = 8.0
    # The pads open to the object's width plus width_margin on each side (at most fully), and the object must leave
    # fit_margin of the fully open pads' 77.8 mm: the 73 mm gelatin box lying flat fits with 3 mm, not with the 6 mm
    # this was before (alone in the bin 7 -> 10 / 10 delivered; docs/history.md).
    width_margin: float = 0.006
    fit_margin: float = 0.003
    finger_width: float = 0.02
    finger_thickness: float = 0.012
    # The fingertips (and, before hand_clearance, the hand's body) may come 8 mm into what the height map shows under
    # them (a neighbour's top gives way or is pushed aside in physics) and grasps may be 6 mm deep: on 12 training
    # heaps of 20 this finds 30 grasps (26 lift in physics) where 4 mm clearance and 12 mm depth found 20 (18 lift);
    # on the evaluation seeds it more than doubled every setup's success at heap 20 (docs/history.md).
    clearance: float = -0.008
    # The hand's body (208 x 60 mm, from 35 mm above the pads' centre) is not checked against the height map by
    # default (null), as GQ-CNN, which the paper uses, does not check it: where it meets a taller neighbour, physics
    # decides (the neighbour gives way, or the hand stops higher and the grasp may fail). On the 40 validation heaps of
    # 20 this took setup 1 from 17 to 23 and setup 2 from 24 to 27 successes within 17 actions against the check at
    # the fingers' -8 mm (docs/history.md). A number checks it with that clearance (m; negative: may come that far in).
    hand_clearance: float | None = None
    max_depth: float = 0.03
    # Where the part of the OOI that reaches the pads' height lies more than this (m) off the contacts' midpoint, the
    # hand centres on it, or the candidate is refused where the open hand cannot clear both contacts from there
    # (mssearch/policies/grasp.py; docs/history.md measures it); null: always on the midpoint, as before.
    max_offset: float | None = 0.003
    min_depth: float = 0.006
    # Where the OOI has a cavity at least a fingertip wide, this deep (m) below its rim (a bowl, an upright mug), the
    # planner also plans on the rim, with one finger inside (mssearch/policies/grasp.py, _Context.solid_part); null:
    # outer contacts only, as before.
    rim_depth: float | None = 0.01
    edge_sigma_px: float = 1.5
    seed: int = 0


@dataclass
class FspConfig:
    """The free space push policy (mssearch/policies/fsp.py); lengths in metres."""

    distance: float = 0.10
    behind: float = 0.02
    finger_width: float = 0.02
    clearance: float = 0.004
    expected_shift: float = 0.05


@dataclass
class PushPolicyConfig:
    """The learned push policy plug-in: ``checkpoint`` is an exported push_policy.pt (mssearch train push);
    ``samples`` > 0 turns on its wall fallback: that many uniform action draws, ranked by its critic, when its
    deterministic push would meet a bin wall. Off by default: it lifts the reward per push in the push env, but in
    the hierarchy it turns skips into pushes that gain nothing (setups 2 and 4, 4 x 100 episodes: 65 successes within
    17 actions with 16 draws vs 71 without, and longer episodes; docs/history.md)."""

    checkpoint: str | None = None
    samples: int = 0


@dataclass
class AspConfig:
    """The heuristic action selection policy's thresholds (Mechanical Search): grasp if q_grasp >= grasp,
    else push if q_push >= push, else skip."""

    # The grasp planner's robust quality is the share of perturbed grasps that stay feasible; 0.0 takes every
    # feasible grasp (-1 is infeasible). Measured: attempted grasps of quality below 0.25 lifted 57-75% of the
    # time in the benchmark's records (n=58), and on 40 validation heaps of 20 (seeds 900,000-900,039, outside
    # the evaluation seeds) 0.0 beat the former 0.25 within 17 actions in setup 2 (24 vs 22) and setup 1 (17
    # vs 15), turning no success into a failure (docs/history.md). The FSP's quality is 0.5 for no predicted
    # free-space gain; 0.3 admits small predicted losses, since in deep heaps any push that moves the OOI can
    # uncover others.
    grasp_threshold: float = 0.0
    push_threshold: float = 0.3
    # The learned ASP (setups 3 and 4): an exported asp_policy.pt from mssearch train asp.
    checkpoint: str | None = None


@dataclass
class HierarchyConfig:
    """How the hierarchy composes its policies (mssearch/policies/hierarchy.py)."""

    # Not in the paper: after an executed push that left its OOI where it was (the OOI's visible mask after it
    # overlaps the one before by at least this IoU), no push is planned for that object again until its mask
    # changes (it moved, or a neighbour covered or uncovered it); failed grasps may be retried. Without it, a
    # deterministic policy facing the same scene repeats the same action: in the sweep of 2026-12-15, setup 2 at
    # heap 20 pushed a racquetball against the wall 25 times, with no motion over the last 16 pushes (IoU 1.0).
    # On the 40 validation heaps and the 8 x 100 sweep it raised or kept every cell (docs/history.md). null: off.
    repeat_iou: float | None = 0.95


@dataclass
class PushEnvConfig:
    """The push sub-POMDP (paper §IV-A): heaps of ``heap`` objects, one OOI, ``pushes`` pushes per episode.

    Rewards are paper Eq. 1 with FS in centimetres (pixels times the bin floor's metres per pixel, x100). A push
    whose path the kinematic pre-check finds hitting a bin (or out of reach) is not executed and earns
    ``infeasible_penalty`` instead. Observations are heights above the bin floor, ``height_scale`` metres -> 1,
    clipped to [0, 1]. The camera renders at ``width`` x ``height`` (crops scale with the width).
    """

    heap: int = 10
    pushes: int = 5
    infeasible_penalty: float = -1.0
    height_scale: float = 0.3
    width: int = 320
    height: int = 240


@dataclass
class SetupConfig:
    """One of the paper's four setups (Table IV): which action-selection and push policies are plugged in."""

    id: int = 1
    asp: AspKind = AspKind.heuristic
    push: PushKind = PushKind.fsp


@dataclass
class EvalConfig:
    """Rollouts (paper §VII): ``episodes`` heaps of the seed split ``split`` (``mssearch/seeds.py``: ``test`` for
    reports, ``validation`` for every choice, ``legacy`` for the evaluation block of earlier versions);
    ``seeds`` replaces them by a list; ``workers`` 0 means one per CPU core; ``threads`` torch threads per worker
    (records do not depend on it); ``record`` = N writes a video and a contact sheet of the first N episodes."""

    episodes: int = 100
    split: Split = Split.test
    workers: int = 0
    threads: int = 1
    seeds: list[int] | None = None
    record: int = 0
    max_actions: int = 25
    progress: bool = True


@dataclass
class TrainConfig:
    """Training (paper §VI-C). Push defaults: 12k episodes of 5 pushes, 5 updates per step; steps and
    frequencies count environment steps (pushes). Seeds: env worker i gets ``seed * 1000 + i``."""

    episodes: int = 12000
    updates_per_step: int = 5
    batch_size: int = 256
    buffer_size: int = 100_000
    init_random_steps: int = 1000
    lr: float = 3e-4
    gamma: float = 0.9
    tau: float = 0.005
    # SAC's initial entropy weight. TorchRL's default 1.0 is large beside rewards of ~0.5 cm: the first push run
    # spent 2,500 of its 3,500 steps letting alpha decay to 0.05 (docs/push_training/); train/push.yaml sets 0.1.
    alpha_init: float = 1.0
    # Push training: pushes that would meet a bin wall are replaced by clear perturbations of them and the executed
    # action is stored (mssearch/rl/push_env.py:WallProjection).
    wall_projection: bool = False
    # Push training: every replay sample mirrored or rotated by a random element of the crop's symmetry group D4,
    # its action with it. ASP training: every replay sample mirrored about a random centre line of the bin, its
    # (x_rel, y_rel) with it (mssearch/rl/symmetry.py).
    symmetry: bool = False
    workers: int = 2
    device: str = "auto"
    threads: int = 0
    checkpoint_every: int = 500
    eval_every: int = 2500
    eval_episodes: int = 10
    resume: str | None = None
    logger: str = "csv"
    progress: bool = True
    seed: int = 0
    # Action selection (DQN, paper §V): episode length, epsilon-greedy schedule over environment steps.
    asp_max_steps: int = 25
    # An episode that ends without the target costs -1 per step left (mssearch/rl/asp_env.py; not in the paper).
    asp_end_cost: bool = True
    # Reward of a skip (paper Eq. 5: -1, as every feasible choice). 0 makes skips free, as they are in evaluation,
    # where only executed actions count: they then count neither towards asp_max_steps nor the end cost
    # (mssearch/rl/asp_env.py).
    asp_skip_reward: float = -1.0
    eps_init: float = 1.0
    eps_end: float = 0.05
    eps_steps: int = 2000
    # Action selection: who acts in the first init_random_steps steps (no updates yet). "random": uniform actions
    # (TorchRL's init_random_frames). "heuristic": the heuristic ASP (asp.grasp_threshold / asp.push_threshold),
    # epsilon-greedy at eps_init, with the epsilon schedule starting after it (mssearch/rl/dqn.py).
    asp_warmup: str = "random"


@dataclass
class BenchConfig:
    """``mssearch bench``: which suite to run and how many repetitions of each primitive."""

    suite: str = "sim"
    repeats: int = 10
    episodes: int = 24
    output: str = "bench.json"
    # Suite ``sweep``: episodes per setup x heap job, and the Hydra launcher (basic, joblib, submitit_local).
    sweep_episodes: int = 10
    sweep_launcher: str = "joblib"
    # Suite ``push_reward``: how many evaluation heaps of mssearch/Push-v0 (5 pushes each, 5 policies).
    push_heaps: int = 50


@dataclass
class ReportConfig:
    """``mssearch report PATH...``: the run or sweep folders whose ``episodes.jsonl`` are merged."""

    paths: list[str] = field(default_factory=list)


@dataclass
class Config:
    """The root config; ``seed`` picks the scene for ``render`` and seeds everything else."""

    command: str = "render"
    seed: int = 0
    heap: int = 10
    setup: SetupConfig = field(default_factory=SetupConfig)
    sim: SimConfig = field(default_factory=SimConfig)
    objects: ObjectsConfig = field(default_factory=ObjectsConfig)
    perception: PerceptionConfig = field(default_factory=PerceptionConfig)
    grasp: GraspConfig = field(default_factory=GraspConfig)
    fsp: FspConfig = field(default_factory=FspConfig)
    asp: AspConfig = field(default_factory=AspConfig)
    push: PushPolicyConfig = field(default_factory=PushPolicyConfig)
    hierarchy: HierarchyConfig = field(default_factory=HierarchyConfig)
    push_env: PushEnvConfig = field(default_factory=PushEnvConfig)
    train: TrainConfig = field(default_factory=TrainConfig)
    eval: EvalConfig = field(default_factory=EvalConfig)
    bench: BenchConfig = field(default_factory=BenchConfig)
    report: ReportConfig = field(default_factory=ReportConfig)


def register_configs() -> None:
    """Register the schemas so that ``conf/config.yaml`` can name ``base_config`` in its defaults."""
    store = ConfigStore.instance()
    store.store(name="base_config", node=Config)


BENCH_SUITES = ("sim", "policies", "push", "push_reward", "asp", "sweep", "graspable")
SWEEP_LAUNCHERS = ("basic", "joblib", "submitit_local")
ASP_WARMUPS = ("random", "heuristic")


def validate(cfg: Any, object_count: int | None = None) -> None:
    """Check values that the schema's types cannot; raise :class:`ConfigError` with a one-line message.

    ``object_count`` is the size of the object set, when known, to check that a heap can be filled (heaps draw
    objects without replacement, paper §VI-B).
    """
    if cfg.setup.id not in (1, 2, 3, 4):
        raise ConfigError(f"setup={cfg.setup.id} is not a setup; valid: 1, 2, 3, 4")
    if cfg.heap < 1:
        raise ConfigError(f"heap={cfg.heap} must be a positive number of objects")
    if object_count is not None and cfg.heap > object_count:
        raise ConfigError(
            f"heap={cfg.heap} needs {cfg.heap} distinct objects but the object set has {object_count}; "
            f"valid: 1..{object_count}"
        )
    counts = {
        "eval.episodes": cfg.eval.episodes,
        "eval.workers": cfg.eval.workers,
        "eval.record": cfg.eval.record,
        "bench.repeats": cfg.bench.repeats,
        "bench.episodes": cfg.bench.episodes,
        "bench.sweep_episodes": cfg.bench.sweep_episodes,
        "perception.min_target_pixels": cfg.perception.min_target_pixels,
        "eval.max_actions": cfg.eval.max_actions,
        "train.episodes": cfg.train.episodes,
        "train.workers": cfg.train.workers,
        "train.batch_size": cfg.train.batch_size,
        "grasp.thin_centres": cfg.grasp.thin_centres,
        "seed": cfg.seed,
    }
    for name, value in counts.items():
        if value < 0:
            raise ConfigError(f"{name}={value} must not be negative")
    if cfg.eval.threads < 1:
        raise ConfigError(f"eval.threads={cfg.eval.threads} must be at least 1 (torch threads per worker)")
    if cfg.bench.sweep_launcher not in SWEEP_LAUNCHERS:
        raise ConfigError(
            f"bench.sweep_launcher={cfg.bench.sweep_launcher} is not a launcher; valid: {', '.join(SWEEP_LAUNCHERS)}"
        )
    if cfg.train.asp_warmup not in ASP_WARMUPS:
        raise ConfigError(f"train.asp_warmup={cfg.train.asp_warmup} is not a warm-up; valid: {', '.join(ASP_WARMUPS)}")
    if cfg.bench.suite not in BENCH_SUITES:
        raise ConfigError(f"bench.suite={cfg.bench.suite} is not a suite; valid: {', '.join(BENCH_SUITES)}")
    if cfg.objects.source == ObjectSource.urdf_dir and not cfg.objects.root:
        raise ConfigError("objects=urdf_dir needs objects.root=PATH, a folder of subfolders holding *.urdf")
    camera = cfg.sim.camera
    if camera.width < 16 or camera.height < 16:
        raise ConfigError(f"sim.camera.width/height={camera.width}x{camera.height} is too small; valid: >= 16")
    if cfg.sim.time_step <= 0 or cfg.sim.time_step > 1.0 / 100.0:
        raise ConfigError(f"sim.time_step={cfg.sim.time_step} is outside (0, 0.01]; 1/240 is the default")
    if cfg.objects.scale <= 0:
        raise ConfigError(f"objects.scale={cfg.objects.scale} must be positive")
    if cfg.grasp.thin_spacing <= 0:
        raise ConfigError(f"grasp.thin_spacing={cfg.grasp.thin_spacing} must be positive (m between thin-part centres)")
    repeat_iou = cfg.hierarchy.repeat_iou
    if repeat_iou is not None and not 0.0 < repeat_iou <= 1.0:
        raise ConfigError(f"hierarchy.repeat_iou={repeat_iou} is outside (0, 1]; null turns the guard off")
