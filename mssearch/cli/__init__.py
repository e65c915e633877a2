"""The ``mssearch`` command line: argv -> Hydra overrides -> checked config -> a plain command function.

``--setup N`` / ``--heap N`` become the overrides ``setup=N`` / ``heap=N``; everything else is a Hydra override.
Before Hydra runs, the overrides are composed once per sweep point and checked (values, object folders, checkpoint
files; no policy is built), so a user's mistake prints one line naming the bad value and exits 2 instead of a
traceback. Commands and their heavy dependencies (torch, TorchRL) are imported only when a command runs, so that
``--help`` and a usage error answer at once.
"""

from __future__ import annotations

import argparse
import itertools
import re
import sys
from collections.abc import Callable, Sequence
from typing import Any

from hydra import compose, initialize_config_module
from hydra.core.global_hydra import GlobalHydra
from hydra.core.override_parser.overrides_parser import OverridesParser
from hydra.errors import HydraException, MissingConfigException
from omegaconf import OmegaConf
from omegaconf.errors import OmegaConfBaseException

from mssearch.cli.experiment import check_experiment, experiment
from mssearch.config import COMMAND_SECTIONS, Config, ConfigError, register_configs
from mssearch.spec import Experiment

CONFIG_MODULE = "mssearch.conf"
USAGE_ERROR = 2

COMMON_OVERRIDES = """\
common overrides:
  seed=S                 scene / run seed (default 0)
  heap=N                 objects per heap (default 10)
  grasp=learned push=learned asp=learned|selection   a setup's components (conf/grasp, conf/push, conf/asp)
  sim.gui=true           open PyBullet's GUI (default: DIRECT, headless)
  sim=all_physics        no kinematic transit or carry (everything in physics)
  sim.camera.width=320 sim.camera.height=240
  objects=urdf_dir objects.root=PATH   load every PATH/NAME/*.urdf instead of the built-in YCB-like set
  hydra.run.dir=DIR      where outputs go (default outputs/<command>/<date>/<time>)
every setting of every command, with its default: docs/configuration.md
"""

COMMANDS_HELP = {
    "train": (
        "train a learned policy: 'push' (SAC, paper §IV), 'asp' (DQN, paper §V), 'grasp' (grasp quality) or "
        "'selection' (DQN over every visible object's grasp and push, setup 5)",
        "  train.workers=2 train.resume=PATH   and the algorithm's section: sac.* (push), dqn.* (asp),\n"
        "  grasp_data.* and grasp_train.* (grasp), selection_data.* and selection_train.* (selection)\n",
    ),
    "eval": (
        "run rollouts of one setup and heap size and write the paper's tables",
        "  --setup N / --heap N    the setup (1-4, paper Table IV; 5, learned selection) and heap size\n"
        "  eval.episodes=100 eval.workers=2\n",
    ),
    "report": (
        "merge every episodes.jsonl below PATH... into one report (Fig. 3b/c, Tables I and III, timings)",
        "  PATH ...                run or sweep folders of 'mssearch eval' (sweeps write one at their end)\n",
    ),
    "render": (
        "build and settle the heap of a seed; write RGB, depth, segmentation and scene.json",
        "  seed=S heap=N           which heap to build\n",
    ),
    "bench": (
        "print and save benchmark figures (suite 'sim': heaps, rendering, physics, primitives)",
        "  bench.repeats=10        primitives measured per mode\n",
    ),
}


class UsageError(Exception):
    """A user's mistake on the command line; printed as one line, exit 2."""


def _one_line(error: BaseException) -> str:
    """The informative lines of a Hydra/OmegaConf error (and of its cause) joined into one line."""
    text = str(error) + ("\n" + str(error.__cause__) if error.__cause__ is not None else "")
    lines = [line.strip() for line in text.splitlines()]
    skip = ("full_key:", "object_type", "reference_type", "To append", "Set the environment", "Available options")
    kept = [line for line in lines if line and not line.startswith(skip)]
    return "; ".join(kept[:2]) if kept else type(error).__name__


def quote_setup(override: str) -> str:
    """``setup=1`` -> ``setup='1'`` (also in sweeps: ``setup=1,2`` -> ``setup='1','2'``).

    Hydra parses ``1`` as an int, and a config-group override must be a string; the setup presets are named by
    their paper number (``conf/setup/1.yaml``), so the CLI quotes the values for the user.
    """
    key, separator, value = override.partition("=")
    if key != "setup" or not separator or not value:
        return override
    values = [item.strip().strip("'\"") for item in value.split(",")]
    return "setup=" + ",".join(f"'{item}'" for item in values)


def _quoted(text: str) -> str:
    """``text`` as a quoted value of Hydra's override grammar (paths may hold commas, '=' or spaces)."""
    return "'" + text.replace("\\", "\\\\").replace("'", "\\'") + "'"


def _expand(overrides: Sequence[str]) -> list[list[str]]:
    """Every combination of a multirun's sweep overrides (``a=1,2 b=x,y`` -> four override lists)."""
    parsed = OverridesParser.create().parse_overrides(list(overrides))
    choices = []
    for override in parsed:
        if override.is_sweep_override():
            key = override.get_key_element()
            choices.append([f"{key}={value}" for value in override.sweep_string_iterator()])
        else:
            choices.append([override.input_line])
    return [list(combination) for combination in itertools.product(*choices)]


def _moved_hint(overrides: Sequence[str]) -> str:
    """For a ``train.KEY`` that is now an algorithm's setting: where it lives (the trainers' schemas split)."""
    from dataclasses import fields

    from mssearch.config import DqnConfig, SacConfig, TrainConfig

    common = {field.name for field in fields(TrainConfig)}
    for override in overrides:
        key = override.partition("=")[0].lstrip("+~")
        name = key.removeprefix("train.")
        if key.startswith("train.") and name not in common:
            homes = [
                f"{section}.{name}"
                for section, schema in (("sac", SacConfig), ("dqn", DqnConfig))
                if name in {field.name for field in fields(schema)}
            ]
            if homes:
                return f"; the trainers' own settings moved: use {' or '.join(homes)}"
    return ""


def compose_config(overrides: Sequence[str], hydra: bool = False) -> Config:
    """Compose the root config with ``overrides`` (no run dir, no logging; ``hydra``: with Hydra's own node, whose
    run and sweep dirs are then resolvable); raise :class:`UsageError`."""
    foreign = _foreign_section(overrides)
    if foreign:
        raise UsageError(foreign)
    register_configs()
    GlobalHydra.instance().clear()
    try:
        with initialize_config_module(config_module=CONFIG_MODULE, version_base="1.3"):
            return compose(config_name="config", overrides=list(overrides), return_hydra_config=hydra)
    except MissingConfigException as error:
        found = re.search(r"Could not find '([^']+)/([^'/]+)'", str(error))
        if found is None:
            raise UsageError(_one_line(error)) from None
        options = ", ".join(error.options or [])
        raise UsageError(f"{found[1]}={found[2]} is not an option; valid: {options}") from None
    except (HydraException, OmegaConfBaseException, ValueError) as error:
        raise UsageError(_one_line(error) + _moved_hint(overrides)) from None
    finally:
        GlobalHydra.instance().clear()


def experiment_for(overrides: Sequence[str]) -> Experiment:
    """The experiment spec of ``overrides`` as the command line would build it (composed, converted; not checked
    against the disk): for scripts and tests."""
    return experiment(compose_config(overrides))


def check_config(cfg: Config) -> None:
    """Value checks, the object set included (a folder without URDFs fails here); a UsageError of one line."""
    try:
        check_experiment(cfg)
    except ConfigError as error:
        raise UsageError(str(error)) from None


def _foreign_section(overrides: Sequence[str]) -> str:
    """The first override of a section that the command does not have (``sac.lr=...`` for ``eval``), as a
    one-line message naming the command's own sections; empty when there is none."""
    command = next((item.partition("=")[2] for item in overrides if item.startswith("command=")), Config.command)
    own = COMMAND_SECTIONS.get(command, ())
    others = {section for sections in COMMAND_SECTIONS.values() for section in sections} - set(own)
    for override in overrides:
        key = override.partition("=")[0].lstrip("+~")
        if key.split(".")[0] in others:
            name = command.replace("_", " ")
            return (
                f"{override}: 'mssearch {name}' has no {key.split('.')[0]} section; its own: "
                f"{', '.join(own) or 'none'} (besides the world's and the setup's)"
            )
    return ""


def check_output_dir(cfg: Any, multirun: bool) -> None:
    """The run dir (``hydra.run.dir``), or a sweep's dir (``hydra.sweep.dir``), of a config composed with Hydra's
    node can be made and written: a UsageError naming it otherwise, before any work is done."""
    from mssearch.io import writable_folder

    key = "hydra.sweep.dir" if multirun else "hydra.run.dir"
    try:
        folder = OmegaConf.select(cfg, key)
    except OmegaConfBaseException as error:
        raise UsageError(_one_line(error)) from None
    why = writable_folder(folder)
    if why is not None:
        raise UsageError(f"{key}={folder} cannot be written: {why}; valid: a folder path this user may write")


def run_hydra(command: str, task: Callable[[Any], Any], overrides: Sequence[str], multirun: bool) -> None:
    """Run ``task`` through Hydra's own entry point, so that run dirs, sweeps and launchers all apply."""
    import hydra

    register_configs()

    @hydra.main(config_path=f"pkg://{CONFIG_MODULE}", config_name="config", version_base="1.3")
    def hydra_task(cfg: Any) -> Any:
        # The one place where a user's mistake found while the task runs (a checkpoint, a resume file, a URDF that
        # does not load, also reported by a worker) becomes one line and exit 2 rather than Hydra's traceback.
        try:
            return task(experiment(cfg))
        except ConfigError as error:
            print(f"mssearch {command.replace('_', ' ')}: {error}", file=sys.stderr)
            raise SystemExit(USAGE_ERROR) from None

    saved = sys.argv
    sys.argv = [f"mssearch {command}", *(["--multirun"] if multirun else []), *overrides]
    try:
        hydra_task()
    finally:
        sys.argv = saved


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="mssearch",
        description="Mechanical Search experiment runner: a simulated Panda retrieves a target from a heap by "
        "pushing and grasping (Zenkri et al., 'Hierarchical Policy Learning for Mechanical Search').",
        epilog=COMMON_OVERRIDES + "\nRun 'mssearch COMMAND --help' for a command's own overrides.",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    commands = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, (summary, extra) in COMMANDS_HELP.items():
        sub = commands.add_parser(
            name,
            help=summary,
            description=summary,
            epilog=(extra and f"{name} overrides:\n{extra}\n") + COMMON_OVERRIDES,
            formatter_class=argparse.RawDescriptionHelpFormatter,
        )
        if name == "train":
            sub.add_argument("policy", choices=["push", "asp", "grasp", "selection"], help="which policy to train")
        if name == "report":
            sub.add_argument("paths", nargs="*", metavar="PATH", help="run or sweep folders to merge")
        if name == "bench":
            sub.add_argument("suite", nargs="?", default=None, help="which benchmark suite (default: sim)")
        sub.add_argument("--setup", type=str, help="setup 1-5 (the override setup=N)")
        sub.add_argument("--heap", type=str, help="heap size (the override heap=N)")
        sub.add_argument("-m", "--multirun", action="store_true", help="Hydra multirun: sweep a=1,2 b=x,y")
        sub.add_argument("overrides", nargs="*", metavar="KEY=VALUE", help="Hydra overrides")
    return parser


def _tasks() -> dict[str, Callable[[Any], Any]]:
    from mssearch.bench import bench
    from mssearch.eval.evaluator import evaluate
    from mssearch.eval.sweep import report
    from mssearch.render import render
    from mssearch.rl.asp.dqn import train_asp
    from mssearch.rl.grasp.supervised import train_grasp
    from mssearch.rl.push.sac import train_push
    from mssearch.rl.selection.offline import train_selection

    return {
        "render": render,
        "bench": bench,
        "eval": evaluate,
        "train_push": train_push,
        "train_asp": train_asp,
        "train_grasp": train_grasp,
        "train_selection": train_selection,
        "report": report,
    }


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``mssearch`` console script; returns the exit status."""
    parser = _parser()
    args, unknown = parser.parse_known_args(argv)
    if args.command is None:
        parser.print_help()
        return USAGE_ERROR
    bad_flags = [item for item in unknown if item.startswith("-")]
    if bad_flags:
        print(
            f"mssearch {args.command}: unknown option {bad_flags[0]}; see 'mssearch {args.command} --help'",
            file=sys.stderr,
        )
        return USAGE_ERROR
    overrides = [*args.overrides, *unknown]
    if getattr(args, "paths", None):  # 'report PATH... KEY=VALUE...': an existing path is a path
        from pathlib import Path

        items, args.paths = args.paths, []
        for item in items:
            (args.paths if Path(item).exists() or "=" not in item else overrides).append(item)
    suite = getattr(args, "suite", None)
    if suite and "=" in suite:
        overrides.insert(0, suite)
        args.suite = None
    if args.setup is not None:
        overrides.append(f"setup={args.setup}")
    if args.heap is not None:
        overrides.append(f"heap={args.heap}")
    if getattr(args, "paths", None):
        overrides.append("report.paths=[" + ",".join(_quoted(path) for path in args.paths) + "]")
    if getattr(args, "suite", None):
        overrides.append(f"bench.suite={args.suite}")
    overrides = [quote_setup(override) for override in overrides]
    name = args.command if args.command != "train" else f"train_{args.policy}"
    overrides.append(f"command={name}")
    try:
        points = _expand(overrides) if args.multirun else [overrides]
        for index, point in enumerate(points):
            cfg = compose_config(point, hydra=index == 0)  # the first also names the run or sweep dir
            check_config(cfg)
            if index == 0:
                check_output_dir(cfg, args.multirun)
    except UsageError as error:
        print(f"mssearch {args.command}: {error}", file=sys.stderr)
        return USAGE_ERROR
    except HydraException as error:
        print(f"mssearch {args.command}: {_one_line(error)}", file=sys.stderr)
        return USAGE_ERROR
    tasks = _tasks()
    try:
        run_hydra(name, tasks[name], overrides, args.multirun)
    except SystemExit as stop:  # a user's mistake inside the task (2), an interrupted training run (130)
        return stop.code if isinstance(stop.code, int) else 1
    return 0


def console() -> None:
    sys.exit(main())


if __name__ == "__main__":
    console()
