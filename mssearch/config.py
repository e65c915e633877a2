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
    selection = "selection"  # setup 5: a learned choice of (object, action) over all visible objects


class PushKind(str, Enum):
    fsp = "fsp"
    learned = "learned"


class GraspKind(str, Enum):
    analytic = "analytic"
    learned = "learned"


@dataclass
class CameraConfig:
    """The depth camera's resolution (its pose and field of view: ``mssearch/sim/cell.py``)."""

    width: int = 640
    height: int = 480


@dataclass
class SimConfig:
    """What a user sets of the physics world (``mssearch/sim/cell.py``'s :class:`WorkCell` holds the rest of the
    work cell's constants and says what each means): the GUI, the time step, kinematic free-space transit and carry
    (``sim=all_physics`` turns both off), early ends of retreats and empty lifts, the descent and push speeds (m/s),
    the solver iterations from a grasp's squeeze to its release, and the camera's resolution."""

    gui: bool = False
    time_step: float = 1.0 / 240.0
    kinematic_transit: bool = True
    kinematic_carry: bool = True
    early_end: bool = True
    descend_speed: float = 0.2
    push_speed: float = 0.1
    grasp_solver_iterations: int = 100
    camera: CameraConfig = field(default_factory=CameraConfig)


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
    """The analytic antipodal grasp planner (``mssearch/policies/grasp.py``); lengths in m.

    ``centres`` x ``angles`` candidates on the OOI's mask, the ``robust_candidates`` best scored by
    ``perturbations`` perturbed copies (centre, angle, friction in [``friction_low``, ``friction``]). The pads open
    to the object's width plus ``width_margin`` a side; fingertips may come ``clearance`` into what the height map
    shows under them (negative: into it); grasps are ``min_depth`` to ``max_depth`` deep.
    """

    centres: int = 8
    angles: int = 10
    friction: float = 0.8
    friction_low: float = 0.5
    perturbations: int = 50
    robust_candidates: int = 2
    centre_noise: float = 0.004
    angle_noise_deg: float = 8.0
    width_margin: float = 0.006
    clearance: float = -0.008
    max_depth: float = 0.03
    min_depth: float = 0.006
    edge_sigma_px: float = 1.5
    seed: int = 0


@dataclass
class FspConfig:
    """The free space push policy (``mssearch/policies/fsp.py``); lengths in m. ``distance`` is every push's
    length, learned pushes included."""

    distance: float = 0.10
    behind: float = 0.02
    clearance: float = 0.004
    expected_shift: float = 0.05


@dataclass
class LearnedGraspConfig:
    """The learned grasp plug-in (``grasp=learned``): ``checkpoint``, a grasp_policy.pt written by
    ``mssearch train grasp`` (none: the shipped one), ``samples`` candidates scored per object, and ``planned`` of
    the analytic planner's (its grasp and perturbations of it; 0: none). A network that takes the approach
    (``grasp_train.approach``) also scores the tilted candidates its export names (``meta.tilted``). ``reach``
    > 0: the chosen grasp is the best-scored one the grasp primitive would execute, its kinematic pre-check (the
    Panda's reach and the two bins) asked of the candidates in the order of their scores, at most ``reach`` of
    them (none passing: the best-scored, as with 0); 8 by default, chosen on validation heaps (docs/results.md)."""

    checkpoint: str | None = None
    samples: int = 32
    planned: int = 3
    reach: int = 8


@dataclass
class PushPolicyConfig:
    """The learned push policy plug-in: ``checkpoint`` is an exported push_policy.pt (``mssearch train push``);
    none: the shipped one."""

    checkpoint: str | None = None


@dataclass
class AspConfig:
    """Action selection. Heuristic (Mechanical Search): grasp if q_grasp >= ``grasp_threshold``, else push if
    q_push >= ``push_threshold``, else skip; ``grasp_threshold`` null is the grasp policy's own: 0.0 for the
    analytic planner, whose quality is the share of perturbed copies that stay feasible (every feasible grasp), 0.5
    for the learned one, whose quality is P(lift) (chosen on validation); the FSP's 0.5 means no predicted
    free-space gain. Learned (setups 3 and 4): ``checkpoint``, an exported asp_policy.pt (``mssearch train asp``);
    none: the shipped one."""

    grasp_threshold: float | None = None
    push_threshold: float = 0.3
    checkpoint: str | None = None


@dataclass
class SelectionConfig:
    """The learned selection over all visible objects (``asp=selection``, setup 5): ``checkpoint``, a
    selection_policy.pt written by ``mssearch train selection``; none: the shipped one. A grasp is a pair the
    selection may choose where its quality is at least ``grasp_threshold``: 0.0 offers every planned grasp; null
    is the grasp policy's own threshold, as for ``asp.grasp_threshold``."""

    checkpoint: str | None = None
    grasp_threshold: float | None = 0.0


@dataclass
class PushEnvConfig:
    """The push sub-POMDP (paper §IV-A, ``mssearch/rl/push/env.py``): heaps of ``heap`` objects, one OOI,
    ``pushes`` pushes per episode; a push the kinematic pre-check refuses earns ``infeasible_penalty``. The camera
    renders at ``width`` x ``height`` (crops scale with the width). ``grasp_gain``: the weight (cm of free space per
    unit of P(lift)) of the layer below's term beside Eq. 1, the gain in the OOI's grasp value (the setup's grasp
    policy's best executable grasp quality) from before the push to after it; 0 is the paper's reward alone."""

    heap: int = 10
    pushes: int = 5
    infeasible_penalty: float = -1.0
    width: int = 320
    height: int = 240
    grasp_gain: float = 0.0


@dataclass
class AspEnvConfig:
    """The action-selection sub-POMDP (paper §V-A, ``mssearch/rl/asp/env.py``): heaps of ``heap`` objects;
    episodes truncated after ``max_steps`` choices or ``max_actions`` executed actions (the rollout's limit)."""

    heap: int = 20
    max_steps: int = 25
    max_actions: int = 25


@dataclass
class SetupConfig:
    """One of the paper's four setups (Table IV), or setup 5 (learned selection over all objects, beyond the
    paper): which action-selection and push policies are plugged in, and the grasp policy (``learned``, the shipped
    grasp network every setup uses by default, or ``analytic``, the antipodal planner)."""

    id: int = 1
    asp: AspKind = AspKind.heuristic
    push: PushKind = PushKind.fsp
    grasp: GraspKind = GraspKind.learned


@dataclass
class OracleConfig:
    """The physics oracle of grasp decisions (``mssearch/eval/oracle.py``; validation and train heaps only): at each
    decision on a visible target, the grasps that each policy of ``grasps`` (grasp components) would offer, then
    ``candidates`` sampled top-down grasps and ``tilted`` sampled grasps tilted up to 30 degrees about and across
    the closing axis, executed from that state in a world of the oracle's own (``candidates`` 0: off), until
    one lifts the target (``exhaustive``: all of them). ``every`` = n judges the decisions after 0, n, 2n, ...
    executed actions only (each costs up to ``candidates`` + ``tilted`` grasps in physics). ``networks`` judges more
    grasp networks beside them, by name: each the learned grasp with that checkpoint (``{new: PATH}``)."""

    candidates: int = 0
    tilted: int = 32
    grasps: list[str] = field(default_factory=lambda: ["analytic", "learned"])
    exhaustive: bool = False
    every: int = 1
    networks: dict[str, str] = field(default_factory=dict)


@dataclass
class EvalConfig:
    """Rollouts (paper §VII): ``episodes`` heaps of the seed split ``split`` (``mssearch/seeds.py``: ``test`` for
    reports, ``validation`` for every choice, ``legacy`` for the evaluation block of earlier versions);
    ``seeds`` replaces them by a list; ``workers`` 0 means one per CPU core; ``threads`` torch threads per worker
    (records do not depend on it); ``record`` = N writes a video and a contact sheet of the first N episodes;
    ``observations`` also stores every step's observation of every visible object, the heuristic ASP's choice and
    the executed one (``observations/``, the data ``mssearch train selection`` learns from; records unchanged);
    ``oracle`` judges the target's grasp decisions in physics (``oracle/``; records unchanged)."""

    episodes: int = 100
    split: Split = Split.test
    workers: int = 0
    threads: int = 1
    seeds: list[int] | None = None
    record: int = 0
    max_actions: int = 25
    progress: bool = True
    observations: bool = False
    oracle: OracleConfig = field(default_factory=OracleConfig)


@dataclass
class TrainConfig:
    """What both trainers' runs share (``mssearch/rl/common/loop.py``): ``workers`` simulation processes, the learner's
    ``device`` (auto: CUDA when present) and torch ``threads`` (0: torch's default), ``resume`` from a
    checkpoint.pt, the ``logger`` (csv, tensorboard), and ``eval_episodes`` validation heaps per periodic
    evaluation. Env worker i of a run at step n is seeded ``seed * 1_000_003 + n + i``."""

    workers: int = 2
    device: str = "auto"
    threads: int = 0
    resume: str | None = None
    logger: str = "csv"
    progress: bool = True
    seed: int = 0
    eval_episodes: int = 10


@dataclass
class SacConfig:
    """SAC for the push policy (paper §IV-B, §VI-C; ``mssearch train push``). The budget is ``episodes`` episodes
    of ``push_env.pushes`` pushes; ``updates_per_step`` updates per push after ``init_random_steps`` random ones.
    Beyond the paper (``docs/training.md``): ``gamma`` 0 (the critic regresses each push's own Eq. 1 reward),
    ``alpha_init`` 0.1, ``wall_projection`` (pushes into a bin wall replaced by clear perturbations, the executed
    action stored) and ``symmetry`` (every replay sample mapped by a random element of the crop's symmetry group
    D4, its action with it)."""

    episodes: int = 12000
    updates_per_step: int = 5
    batch_size: int = 256
    buffer_size: int = 100_000
    init_random_steps: int = 10_000
    lr: float = 3e-4
    gamma: float = 0.0
    tau: float = 0.005
    alpha_init: float = 0.1
    wall_projection: bool = True
    symmetry: bool = True
    checkpoint_every: int = 500
    eval_every: int = 2500


@dataclass
class DqnConfig:
    """DQN for the action selection policy (paper §V-B, §VI-C; ``mssearch train asp``). The budget is ``episodes``
    episodes of ``asp_env``; epsilon from ``eps_init`` to ``eps_end`` over ``eps_steps`` steps after
    ``init_random_steps`` uniform ones. ``symmetry``: every replay sample mirrored about a random centre line of the
    bin, its (x_rel, y_rel) with it (not in the paper; off by default).

    ``demonstrations``: folders of stored episodes (``eval.observations=true`` runs, ``mssearch train selection``
    data) to pretrain on first, DQfD-style (``mssearch/rl/asp/demonstrations.py``): ``pretrain_updates`` updates
    of ``n_step`` TD and the large-margin loss (``margin``, weighted ``margin_weight``) towards the heuristic ASP,
    logged and checked on the held-out episodes 15 times;
    ``episodes`` 0 then trains offline only."""

    episodes: int = 300
    updates_per_step: int = 20
    batch_size: int = 128
    buffer_size: int = 50_000
    init_random_steps: int = 200
    lr: float = 1e-4
    gamma: float = 0.99
    tau: float = 0.005
    eps_init: float = 1.0
    eps_end: float = 0.05
    eps_steps: int = 2000
    symmetry: bool = False
    checkpoint_every: int = 100
    eval_every: int = 1000
    demonstrations: list[str] = field(default_factory=list)
    pretrain_updates: int = 3000
    n_step: int = 3
    margin: float = 0.8
    margin_weight: float = 1.0


@dataclass
class GraspDataConfig:
    """Grasp candidates labelled in physics (``mssearch/rl/grasp/labels.py``): ``states`` heaps per shard (sizes
    drawn from ``heaps``, played for 0 to ``max_actions`` actions of setup 1 first), ``candidates`` per visible
    object; shard ``shard`` of the data seeded by ``seed``. A share ``urdf_share`` of the heaps is built from the URDF
    folder ``urdf_root`` instead of the built-in set (null: PyBullet's own ``random_urdfs``), so that the network
    is not tuned to the built-in primitive shapes. With ``policy`` (a grasp_policy.pt), that network also scores
    ``proposals`` sampled candidates per object and its ``best`` are labelled too: the grasps it would choose, where
    its errors cost the most (play the states with ``grasp=learned`` to get the heaps it leaves behind). ``tilted``
    more sampled candidates per object lean up to ``max_tilt_deg`` about and across the closing axis (stored as
    ``tilt``, rad; the primitive refuses the approaches the Panda cannot reach). The visible target gets
    ``target_candidates`` more sampled candidates, and as many more tilted ones where ``tilted`` > 0; with ``policy``
    and ``target_best`` > 0, the network's best ``target_best`` on the target instead of ``best``, of a pool as much
    larger (``proposals * target_best / best``: the same share of it), where the episodes are decided and its errors
    cost the most. A network that
    takes the approach proposes tilted candidates too, in the share its plug-in scores them."""

    heaps: list[int] = field(default_factory=lambda: [10, 20])
    urdf_share: float = 0.0
    urdf_root: str | None = None
    max_actions: int = 10
    candidates: int = 8
    tilted: int = 0
    max_tilt_deg: float = 30.0
    target_candidates: int = 0
    policy: str | None = None
    proposals: int = 64
    best: int = 4
    target_best: int = 0
    states: int = 100
    shard: int = 0
    seed: int = 0


@dataclass
class GraspTrainConfig:
    """The grasp-quality network's supervised training (``mssearch/rl/grasp/supervised.py``): ``epochs`` over the
    candidates in batches of ``batch_size``, Adam at ``lr`` with ``weight_decay``; ``data`` names more shard
    folders to train on beside the run's own. ``approach``: the network also takes each candidate's tilt (the
    labels' ``tilt``; zero for data without one), and the exported plug-in scores ``tilted_samples`` tilted
    candidates per object beside its top-down ones, as far tilted as ``grasp_data.max_tilt_deg``. The weights'
    initialisation and the batches' order are seeded by ``train.seed``."""

    epochs: int = 30
    approach: bool = False
    tilted_samples: int = 16
    batch_size: int = 256
    lr: float = 1e-3
    weight_decay: float = 1e-4
    data: list[str] = field(default_factory=list)


@dataclass
class SelectionDataConfig:
    """Episodes for the learned selection (``mssearch/rl/selection/data.py``): ``episodes`` heaps per shard on train
    seeds (sizes drawn from ``heaps``), played for up to ``max_actions`` actions by ``behaviour``: ``heuristic``
    (the heuristic ranking and ASP with the setup's grasp and push policies) or ``setup`` (the setup's own policy,
    e.g. setup 5 with a selection network: on-policy data), which with probability ``epsilon`` per step acts on a
    uniformly drawn feasible (object, action) pair instead; shard ``shard`` of the data seeded by ``seed``."""

    behaviour: str = "heuristic"
    heaps: list[int] = field(default_factory=lambda: [10, 20])
    episodes: int = 40
    max_actions: int = 25
    epsilon: float = 0.2
    shard: int = 0
    seed: int = 0


@dataclass
class SelectionTrainConfig:
    """The selection Q-network's training (``mssearch/rl/selection/offline.py``): DQN over the set of (object,
    action) pairs on the stored episodes (this run's shard and every shard or eval ``observations`` folder below
    ``data``), with ``n_step`` returns at discount ``gamma``, double-DQN targets from a network updated softly at
    ``tau``, and DQfD's large-margin loss (weight ``margin_weight``, margin ``margin``) towards the heuristic ASP's
    choice on the same state; ``updates`` Adam steps of ``batch_size`` states at ``lr`` with ``weight_decay``,
    held-out metrics every ``log_every`` and a checkpoint every ``checkpoint_every`` updates; the exported weights
    are those of the lowest held-out loss. Rewards: paper Eq. 5 (+20
    on success, -1 per action), and an episode that ends without the target costs -1 for every action left of
    ``selection_data.max_actions`` (as in the ASP env)."""

    updates: int = 4000
    batch_size: int = 64
    lr: float = 3e-4
    weight_decay: float = 1e-4
    gamma: float = 0.99
    n_step: int = 3
    tau: float = 0.01
    margin: float = 0.8
    margin_weight: float = 1.0
    seed: int = 0
    log_every: int = 200
    checkpoint_every: int = 1000
    data: list[str] = field(default_factory=list)


@dataclass
class BenchConfig:
    """``mssearch bench``: which suite to run, how many repetitions of each primitive and how many episodes;
    suite ``sweep``: episodes per setup x heap job and the Hydra launcher (basic, joblib, submitit_local); suite
    ``profile``: the setups profiled and how many bench heaps of 20 each."""

    suite: str = "sim"
    repeats: int = 10
    episodes: int = 24
    output: str = "bench.json"
    sweep_episodes: int = 10
    sweep_launcher: str = "joblib"
    profile_setups: list[int] = field(default_factory=lambda: [1, 2, 5])
    profile_heaps: int = 1


@dataclass
class ReportConfig:
    """``mssearch report PATH...``: the run or sweep folders whose ``episodes.jsonl`` are merged."""

    paths: list[str] = field(default_factory=list)


@dataclass
class Config:
    """The root config as Hydra composes it; ``seed`` picks the scene for ``render`` and seeds everything else.

    The world's and the components' sections are always present. A command's own sections (``eval``; ``train``
    with ``sac`` and ``push_env`` for ``train push``; ...) are None until the command's preset
    (``conf/command/<command>.yaml``, chosen by the command line) fills them, so that each command offers only the
    settings it reads (``COMMAND_SECTIONS``), and a setting of another command is an error. The command line
    converts the composed root into an experiment spec (``mssearch/spec.py``) once; nothing below it sees the root.
    """

    command: str = "render"
    seed: int = 0
    heap: int = 10
    setup: SetupConfig = field(default_factory=SetupConfig)
    sim: SimConfig = field(default_factory=SimConfig)
    objects: ObjectsConfig = field(default_factory=ObjectsConfig)
    perception: PerceptionConfig = field(default_factory=PerceptionConfig)
    grasp: GraspConfig = field(default_factory=GraspConfig)
    learned_grasp: LearnedGraspConfig = field(default_factory=LearnedGraspConfig)
    selection: SelectionConfig = field(default_factory=SelectionConfig)
    fsp: FspConfig = field(default_factory=FspConfig)
    asp: AspConfig = field(default_factory=AspConfig)
    push: PushPolicyConfig = field(default_factory=PushPolicyConfig)
    eval: EvalConfig | None = None
    report: ReportConfig | None = None
    bench: BenchConfig | None = None
    train: TrainConfig | None = None
    sac: SacConfig | None = None
    push_env: PushEnvConfig | None = None
    dqn: DqnConfig | None = None
    asp_env: AspEnvConfig | None = None
    grasp_data: GraspDataConfig | None = None
    grasp_train: GraspTrainConfig | None = None
    selection_data: SelectionDataConfig | None = None
    selection_train: SelectionTrainConfig | None = None


# The sections each command's preset fills (conf/command/<command>.yaml); the rest stay None.
COMMAND_SECTIONS = {
    "render": (),
    "eval": ("eval",),
    "report": ("report",),
    "bench": ("bench", "eval", "push_env", "asp_env"),  # the suites measure the training envs at these
    "train_push": ("train", "sac", "push_env"),
    "train_asp": ("train", "dqn", "asp_env"),
    "train_grasp": ("train", "grasp_data", "grasp_train"),
    "train_selection": ("train", "selection_data", "selection_train"),
}


def register_configs() -> None:
    """Register the schemas so that ``conf/config.yaml`` can name ``base_config`` in its defaults."""
    store = ConfigStore.instance()
    store.store(name="base_config", node=Config)


BENCH_SUITES = ("sim", "policies", "push", "asp", "grasp", "selection", "sweep", "profile")
SWEEP_LAUNCHERS = ("basic", "joblib", "submitit_local")
SELECTION_BEHAVIOURS = ("heuristic", "setup")
