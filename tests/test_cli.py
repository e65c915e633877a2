"""The command line: help, dispatch, and one-line errors (exit 2, no traceback) for a user's mistakes."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from mssearch.cli import USAGE_ERROR, main


@pytest.mark.parametrize(
    "argv, fragment",
    [
        (["render", "sim.guii=true"], "guii"),
        (["render", "--setup", "6"], "setup=6"),
        (["render", "--setup", "0"], "setup=0"),
        (["render", "heap=40"], "heap=40"),
        (["render", "--heap", "-3"], "heap=-3"),
        (["render", "heap=ten"], "ten"),
        (["render", "eval.episodes=-1"], "eval.episodes=-1"),
        (["render", "eval.threads=0"], "eval.threads=0"),
        (["render", "eval.split=training"], "eval.split"),
        (["render", "objects=urdf_dir"], "objects.root"),
        (["render", "objects=urdf_dir", "objects.root=/nonexistent/folder"], "/nonexistent/folder"),
        (["render", "--frobnicate"], "--frobnicate"),
        (["render", "-m", "heap=5,50"], "heap=50"),
        (["bench", "nosuchsuite"], "nosuchsuite"),
        (["eval", "eval.seeds=[-5]"], "-5 is not a seed"),
        (["render", "hydra.run.dir=/proc/nope"], "hydra.run.dir=/proc/nope"),
        (["eval", "-m", "setup=1,2", "hydra.sweep.dir=/proc/nope"], "hydra.sweep.dir=/proc/nope"),
        (["train", "grasp", "grasp_train.data=[/nonexistent]"], "grasp_train.data: /nonexistent does not exist"),
        (["train", "selection", "selection_train.data=[/nonexistent]"], "selection_train.data: /nonexistent"),
        (["train", "asp", "dqn.demonstrations=[/nonexistent]"], "dqn.demonstrations: /nonexistent"),
        (["eval", "eval.oracle.candidates=8"], "would judge test heaps"),
        (["eval", "eval.oracle.candidates=8", "eval.seeds=[5,3000001]"], "seed 3000001"),
        (["eval", "eval.oracle.candidates=8", "eval.split=validation", "eval.oracle.grasps=[magic]"], "magic"),
        (["eval", "eval.oracle.candidates=-1"], "eval.oracle.candidates=-1"),
        (["eval", "eval.oracle.candidates=8", "eval.split=validation", "+eval.oracle.networks.learned=a"], "already"),
        (["eval", "eval.oracle.candidates=8", "eval.split=validation", "+eval.oracle.networks.new=/no"], "new=/no"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(argv: list[str], fragment: str, capsys: pytest.CaptureFixture) -> None:
    assert main(argv) == USAGE_ERROR
    captured = capsys.readouterr()
    lines = [line for line in captured.err.splitlines() if line.strip()]
    assert len(lines) == 1, captured.err
    assert fragment in lines[0]
    assert "Traceback" not in captured.err + captured.out


def _broken_urdf_folder(root: Path) -> Path:
    """Three loadable random_urdfs objects and one whose URDF does not parse."""
    import shutil

    import pybullet_data

    for index in range(3):
        shutil.copytree(Path(pybullet_data.getDataPath()) / "random_urdfs" / f"00{index}", root / f"object{index}")
    (root / "broken").mkdir()
    (root / "broken" / "broken.urdf").write_text("<robot><link")
    return root


@pytest.mark.parametrize(
    "argv, fragment",
    [
        (["train", "push", "+experiment=smoke", "train.resume=/nonexistent/x.pt"], "train.resume=/nonexistent/x.pt"),
        (["train", "asp", "+experiment=smoke", "train.resume=/nonexistent/x.pt"], "train.resume=/nonexistent/x.pt"),
        (["eval", "--setup", "1", "--heap", "3", "eval.episodes=1", "objects=urdf_dir"], "broken.urdf"),
        (["render", "heap=3", "objects=urdf_dir"], "broken.urdf"),
    ],
)
def test_mistakes_found_while_running_are_one_line_and_exit_2(argv: list[str], fragment: str, tmp_path: Path) -> None:
    """Found inside the Hydra task (a resume file) or before it starts (a URDF of many that does not load)."""
    extra = [f"objects.root={_broken_urdf_folder(tmp_path / 'objects')}"] if "objects=urdf_dir" in argv else []
    result = subprocess.run(
        [sys.executable, "-m", "mssearch.cli", *argv, *extra, f"hydra.run.dir={tmp_path / 'run'}"],
        capture_output=True,
        text=True,
        cwd=tmp_path,
    )
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert result.returncode == USAGE_ERROR, result.stderr
    assert len(lines) == 1 and fragment in lines[0] and lines[0].startswith("mssearch "), result.stderr
    assert "Traceback" not in result.stderr + result.stdout


def test_an_evaluation_worker_reports_a_mistake_as_one_line(tmp_path: Path) -> None:
    """A pool worker's ConfigError (a URDF of the folder that does not load) reaches the parent as itself, one
    line, which the CLI prints and exits 2 with."""
    from mssearch.cli import experiment_for
    from mssearch.config import ConfigError
    from mssearch.eval.evaluator import _run_pool

    root = _broken_urdf_folder(tmp_path / "objects")
    cfg = experiment_for(["command=eval", "heap=3", "objects=urdf_dir", f"objects.root={root}"])
    written: list[dict] = []
    with pytest.raises(ConfigError) as error:
        _run_pool(cfg, [1, 2], 2, tmp_path, written.append)
    assert "broken.urdf" in str(error.value) and "\n" not in str(error.value) and not written


def test_a_data_folder_that_holds_nothing_and_an_unwritable_run_dir_are_named(
    tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    empty = tmp_path / "empty"
    empty.mkdir()
    (tmp_path / "a_file").write_text("")
    for argv, fragment in [
        (["train", "grasp", f"grasp_train.data=[{empty}]"], f"{empty} holds no grasp label shards"),
        (["train", "selection", f"selection_train.data=[{empty}]"], f"{empty} holds no stored episodes"),
        (["render", f"hydra.run.dir={tmp_path / 'a_file' / 'run'}"], "is not a folder"),
    ]:
        assert main(argv) == USAGE_ERROR, argv
        err = capsys.readouterr().err.strip()
        assert fragment in err and "\n" not in err, err
    assert sorted(path.name for path in tmp_path.iterdir()) == ["a_file", "empty"]  # nothing made


def test_folder_without_urdfs_is_named(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    (tmp_path / "empty_object").mkdir()
    assert main(["render", "objects=urdf_dir", f"objects.root={tmp_path}"]) == USAGE_ERROR
    err = capsys.readouterr().err.strip()
    assert str(tmp_path) in err and "urdf" in err.lower() and "\n" not in err


def test_help_lists_commands_and_overrides(capsys: pytest.CaptureFixture) -> None:
    with pytest.raises(SystemExit) as exit_code:
        main(["--help"])
    assert exit_code.value.code == 0
    text = capsys.readouterr().out
    for word in ("train", "eval", "report", "render", "bench", "sim.gui=true", "objects.root"):
        assert word in text
    with pytest.raises(SystemExit):
        main(["eval", "--help"])
    assert "--setup" in capsys.readouterr().out


def test_render_writes_images_and_scene(tmp_path: Path) -> None:
    out = tmp_path / "run"
    assert (
        main(["render", "seed=4", "heap=6", "sim.camera.width=160", "sim.camera.height=120", f"hydra.run.dir={out}"])
        == 0
    )
    scene = json.loads((out / "scene.json").read_text())
    assert scene["seed"] == 4 and len(scene["objects"]) == 6
    assert scene["target_name"] in {item["name"] for item in scene["objects"]}
    for name in ("rgb.png", "depth.png", "segmentation.png", "depth.npy"):
        assert (out / name).stat().st_size > 0
    assert (out / ".hydra" / "config.yaml").exists()


def test_console_script_error_has_no_traceback(tmp_path: Path) -> None:
    script = Path(sys.executable).parent / "mssearch"
    result = subprocess.run([str(script), "render", "--setup", "9"], cwd=tmp_path, capture_output=True, text=True)
    assert result.returncode == USAGE_ERROR
    assert "Traceback" not in result.stderr and result.stderr.strip().count("\n") == 0
    assert "setup=9" in result.stderr


def test_an_atomic_write_makes_its_folder(tmp_path: Path) -> None:
    """``bench.output=sub/bench.json`` once lost a finished suite's figures to a missing folder."""
    from mssearch.io import atomic_write_text

    atomic_write_text(tmp_path / "sub" / "deeper" / "bench.json", "[]")
    assert (tmp_path / "sub" / "deeper" / "bench.json").read_text() == "[]"
    assert [path.name for path in (tmp_path / "sub" / "deeper").iterdir()] == ["bench.json"]  # no temporary left
    mode = (tmp_path / "sub" / "deeper" / "bench.json").stat().st_mode & 0o777
    umask = os.umask(0)
    os.umask(umask)
    assert mode == 0o666 & ~umask  # as open() would make it, not mkstemp's 0600
