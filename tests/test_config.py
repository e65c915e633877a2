"""Config composition for every group and the typed validation of bad values."""

from __future__ import annotations

import pytest
from omegaconf import OmegaConf

from mssearch.cli import UsageError, compose_config, quote_setup
from mssearch.config import AspKind, ConfigError, ObjectSource, PushKind, validate
from tests.conftest import REPO


@pytest.mark.parametrize(
    "setup, asp, push",
    [
        ("1", AspKind.heuristic, PushKind.fsp),
        ("2", AspKind.heuristic, PushKind.learned),
        ("3", AspKind.learned, PushKind.fsp),
        ("4", AspKind.learned, PushKind.learned),
    ],
)
def test_every_setup_composes_with_its_components(setup: str, asp: AspKind, push: PushKind) -> None:
    cfg = compose_config([quote_setup(f"setup={setup}")])
    assert cfg.setup.id == int(setup)
    assert cfg.setup.asp == asp and cfg.setup.push == push


def test_every_group_option_composes() -> None:
    conf = REPO / "conf"
    groups = [folder.name for folder in conf.iterdir() if folder.is_dir() and not folder.name.startswith("_")]
    assert {"setup", "sim", "objects", "experiment", "cluster"} <= set(groups)
    for group in groups:
        for option in sorted((conf / group).glob("*.yaml")):
            optional = group in ("experiment", "cluster")  # not in the defaults list: added with +
            override = f"+{group}={option.stem}" if optional else quote_setup(f"{group}={option.stem}")
            extra = ["objects.root=/tmp"] if option.stem == "urdf_dir" else []
            cfg = compose_config([override, *extra])
            assert OmegaConf.to_container(cfg, resolve=True)


def test_presets_change_what_they_say() -> None:
    physics = compose_config(["sim=all_physics"])
    assert physics.sim.kinematic_transit is False and physics.sim.kinematic_carry is False
    assert physics.sim.camera.width == 640
    smoke = compose_config(["+experiment=smoke"])
    assert smoke.eval.episodes == 2
    urdf = compose_config(["objects=urdf_dir", "objects.root=/data"])
    assert urdf.objects.source == ObjectSource.urdf_dir and urdf.objects.root == "/data"


@pytest.mark.parametrize(
    "override, fragment",
    [
        ("sim.guii=true", "guii"),
        ("heap=ten", "ten"),
        ("setup='7'", "setup=7"),
        ("objects=nope", "objects=nope"),
        ("sim.camera.width=wide", "wide"),
    ],
)
def test_bad_overrides_fail_while_composing(override: str, fragment: str) -> None:
    with pytest.raises(UsageError) as error:
        compose_config([override])
    message = str(error.value)
    assert fragment in message and "\n" not in message


@pytest.mark.parametrize(
    "override, fragment",
    [
        ("heap=0", "heap=0"),
        ("heap=30", "heap=30"),
        ("eval.episodes=-1", "eval.episodes=-1"),
        ("eval.workers=-2", "eval.workers=-2"),
        ("sim.time_step=0.5", "sim.time_step"),
        ("bench.suite=fast", "fast"),
        ("train.asp_warmup=heuristc", "heuristc"),
        ("hierarchy.repeat_iou=1.5", "hierarchy.repeat_iou=1.5"),
        ("hierarchy.repeat_iou=0", "hierarchy.repeat_iou=0"),
        ("grasp.thin_centres=-1", "grasp.thin_centres=-1"),
        ("grasp.thin_spacing=0", "grasp.thin_spacing=0"),
    ],
)
def test_validation_rejects_bad_values(override: str, fragment: str) -> None:
    cfg = compose_config([override])
    with pytest.raises(ConfigError) as error:
        validate(cfg, object_count=29)
    assert fragment in str(error.value) and "\n" not in str(error.value)


def test_validation_accepts_defaults_and_a_full_heap() -> None:
    validate(compose_config(["heap=29"]), object_count=29)


def test_quote_setup_quotes_single_values_and_sweeps() -> None:
    assert quote_setup("setup=1") == "setup='1'"
    assert quote_setup("setup=1,2,3,4") == "setup='1','2','3','4'"
    assert quote_setup("heap=1,2") == "heap=1,2"


def test_a_training_preset_sets_its_heap_and_the_command_line_wins() -> None:
    assert compose_config(["train=asp"]).heap == 20  # paper §VI-C: the ASP trains on heaps of 20
    assert compose_config(["train=push"]).push_env.heap == 10
    assert compose_config(["train=asp", "heap=15"]).heap == 15
    assert compose_config([]).heap == 10
