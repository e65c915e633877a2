"""Config composition for every group and the typed validation of bad values."""

from __future__ import annotations

import pytest
from omegaconf import OmegaConf

from mssearch.cli import UsageError, compose_config, quote_setup
from mssearch.cli.experiment import user_leaves, validate
from mssearch.config import COMMAND_SECTIONS, AspKind, ConfigError, ObjectSource, PushKind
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
    smoke = compose_config(["command=eval", "+experiment=smoke"])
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
        ("command=eval eval.episodes=-1", "eval.episodes=-1"),
        ("command=eval eval.workers=-2", "eval.workers=-2"),
        ("sim.time_step=0.5", "sim.time_step"),
        ("command=bench bench.suite=fast", "fast"),
        ("command=train_push sac.episodes=-1", "sac.episodes=-1"),
        ("command=train_asp dqn.batch_size=-4", "dqn.batch_size=-4"),
    ],
)
def test_validation_rejects_bad_values(override: str, fragment: str) -> None:
    cfg = compose_config(override.split())
    with pytest.raises(ConfigError) as error:
        validate(cfg, object_count=29)
    assert fragment in str(error.value) and "\n" not in str(error.value)


def test_validation_accepts_defaults_and_a_full_heap() -> None:
    validate(compose_config(["heap=29"]), object_count=29)


def test_quote_setup_quotes_single_values_and_sweeps() -> None:
    assert quote_setup("setup=1") == "setup='1'"
    assert quote_setup("setup=1,2,3,4") == "setup='1','2','3','4'"
    assert quote_setup("heap=1,2") == "heap=1,2"


def test_each_trainer_has_its_own_schema_with_the_papers_budget() -> None:
    asp, push = compose_config(["command=train_asp"]), compose_config(["command=train_push"])
    assert asp.asp_env.heap == 20 and asp.dqn.episodes == 300  # paper §VI-C: the ASP trains on heaps of 20
    assert push.push_env.heap == 10 and push.sac.episodes == 12000 and push.push_env.pushes == 5
    assert compose_config(["command=train_asp", "asp_env.heap=15"]).asp_env.heap == 15 and asp.heap == 10
    # A SAC setting is not a DQN setting: the schemas are separate, and a typo fails while composing.
    assert "alpha_init" in push.sac and "alpha_init" not in asp.dqn and "eps_steps" not in push.sac
    assert asp.sac is None and push.dqn is None  # each command holds its own sections only
    with pytest.raises(UsageError):
        compose_config(["command=train_asp", "dqn.alpha_init=0.1"])


@pytest.mark.parametrize(
    "overrides, section",
    [
        (["sac.lr=0.1"], "sac"),
        (["command=train_asp", "sac.lr=0.1"], "sac"),
        (["command=train_push", "eval.episodes=3"], "eval"),
    ],
)
def test_a_setting_of_another_command_is_one_line_naming_the_commands_own(overrides: list, section: str) -> None:
    with pytest.raises(UsageError) as error:
        compose_config(overrides)
    message = str(error.value)
    assert f"has no {section} section" in message and "its own:" in message and "\n" not in message


def test_every_command_offers_at_most_85_settings() -> None:
    """The leaves a user can override, per command: the world's, the setup's components' and the command's own
    (the bench, which offers the eval section and both training envs, has the most: 81)."""
    for command, sections in COMMAND_SECTIONS.items():
        leaves = user_leaves(compose_config([f"command={command}"]))
        assert len(leaves) <= 85, f"{command}: {len(leaves)} settings"
        assert {leaf.split(".")[0] for leaf in leaves} >= set(sections)
        others = {name for names in COMMAND_SECTIONS.values() for name in names} - set(sections)
        assert not {leaf.split(".")[0] for leaf in leaves} & others, command


def test_the_presets_repeat_no_schema_default() -> None:
    """One source of defaults: every value a preset in conf/ sets differs from the schema's default there. (The
    options of the ``setup``, ``objects`` and component groups name their choices in full: setup 1 says FSP.)"""
    from dataclasses import fields
    from pathlib import Path

    from omegaconf import OmegaConf

    import mssearch.config as schemas
    from mssearch.config import Config

    full = Config()  # every command's sections filled, so that a preset's value of any of them is checked
    for field in fields(Config):
        if getattr(full, field.name) is None:
            kind = str(field.type).split(" |")[0]
            setattr(full, field.name, getattr(schemas, kind)())
    schema = OmegaConf.structured(full)
    conf = Path(__file__).resolve().parents[1] / "conf"
    for path in sorted(conf.rglob("*.yaml")):
        if path.parent.name in ("setup", "objects", "grasp", "push", "asp"):
            continue
        values = OmegaConf.load(path)
        group = path.parent.relative_to(conf).as_posix()
        package_global = "@package _global_" in path.read_text() or group in (".", "cluster", "experiment")
        root = values if package_global else OmegaConf.create({group: values})
        for key in [k for k in _leaves(OmegaConf.to_container(root)) if not k.startswith(("defaults", "hydra"))]:
            if OmegaConf.select(schema, key) is not None and key not in ("setup.id", "command"):
                default, given = OmegaConf.select(schema, key), OmegaConf.select(root, key)
                assert str(getattr(default, "value", default)) != str(given), (
                    f"{path.name}: {key}={given} is the default"
                )


def _leaves(node: dict, prefix: str = "") -> list[str]:
    keys = []
    for key, value in node.items():
        keys += _leaves(value, f"{prefix}{key}.") if isinstance(value, dict) else [f"{prefix}{key}"]
    return keys


def test_a_trainer_setting_under_train_says_where_it_moved() -> None:
    with pytest.raises(UsageError) as error:
        compose_config(["command=train_push", "train.episodes=5"])
    assert str(error.value).endswith("use sac.episodes or dqn.episodes") and "\n" not in str(error.value)
    with pytest.raises(UsageError) as error:
        compose_config(["command=train_push", "train.alpha_init=0.2"])
    assert str(error.value).endswith("use sac.alpha_init")
    with pytest.raises(UsageError) as error:  # a plain typo gets no hint
        compose_config(["command=train_push", "train.wrokers=2"])
    assert "moved" not in str(error.value)


def test_the_configuration_page_names_every_setting_of_every_command() -> None:
    """docs/configuration.md (``scripts/config_reference.py``) lists each setting a user can override, with its
    current default: a setting added, removed or changed without rewriting the page fails here."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("config_reference", REPO / "scripts" / "config_reference.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    page = (REPO / "docs" / "configuration.md").read_text()
    assert page == module.page(), "docs/configuration.md is stale: run python scripts/config_reference.py"
    for command in COMMAND_SECTIONS:
        for leaf in user_leaves(compose_config([f"command={command}"])):
            assert f"`{leaf}`" in page, leaf


def test_each_slot_is_a_group_a_setup_chooses_and_the_command_line_overrides() -> None:
    assert compose_config(["grasp=learned"]).setup.grasp.value == "learned"
    five = compose_config([quote_setup("setup=5")]).setup
    assert (five.grasp.value, five.push.value, five.asp.value) == ("learned", "learned", "selection")
    assert compose_config([quote_setup("setup=5"), "grasp=analytic"]).setup.grasp.value == "analytic"
    assert compose_config(["grasp=learned", quote_setup("setup=2")]).setup.grasp.value == "learned"  # 1-4 keep it
    assert compose_config(["asp=selection", "grasp.centres=4"]).grasp.centres == 4  # the section is not the group
    with pytest.raises(UsageError) as error:
        compose_config(["grasp=nope"])
    assert "grasp=nope is not an option; valid: analytic, learned" in str(error.value)
