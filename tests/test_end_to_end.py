"""Slow tier: the installed console script end to end, and the wheel installed into another virtualenv."""

from __future__ import annotations

import json
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

import pytest

from tests.conftest import REPO

SCRIPT = Path(sys.executable).parent / "mssearch"


@pytest.mark.slow
def test_render_from_another_working_directory(tmp_path: Path) -> None:
    result = subprocess.run(
        [str(SCRIPT), "render", "seed=2", "heap=20"], cwd=tmp_path, capture_output=True, text=True, timeout=600
    )
    assert result.returncode == 0, result.stderr
    scenes = list((tmp_path / "outputs" / "render").glob("*/*/scene.json"))
    assert len(scenes) == 1
    scene = json.loads(scenes[0].read_text())
    assert len(scene["objects"]) == 20 and len(scene["outside_bin"]) <= 1


def _bench(tmp_path: Path, suite: str, *overrides: str) -> tuple[str, dict[str, dict]]:
    """Run ``mssearch bench SUITE`` into ``tmp_path``; its stdout and bench.json's rows by metric."""
    result = subprocess.run(
        [str(SCRIPT), "bench", suite, *overrides, f"hydra.run.dir={tmp_path}"],
        capture_output=True,
        text=True,
        timeout=1200,
    )
    assert result.returncode == 0, result.stderr
    return result.stdout, {row["metric"]: row for row in json.loads((tmp_path / "bench.json").read_text())}


@pytest.mark.slow
def test_bench_sim_prints_and_writes_every_figure(tmp_path: Path) -> None:
    stdout, rows = _bench(tmp_path, "sim", "bench.repeats=2")
    for metric in (
        "heap build + settle, 10 objects",
        "heap build + settle, 20 objects",
        "render 640x480",
        "render 320x240",
        "physics step, 20 objects",
    ):
        assert rows[metric]["value"] > 0 and metric in stdout
    assert any(metric.startswith("push all-physics") for metric in rows)
    assert any(metric.startswith("grasp, 20 objects") for metric in rows)


@pytest.mark.slow
def test_bench_policies_without_episodes_prints_the_planning_rows_only(tmp_path: Path) -> None:
    # bench.episodes=0 once ran the test split's 100 heaps (an empty eval.seeds means "the split's first ones")
    _, rows = _bench(tmp_path, "policies", "bench.repeats=1", "bench.episodes=0")
    planning = [metric for metric in rows if "planning" in metric and "per object" in metric]
    assert len(planning) == 3 and all(rows[metric]["value"] > 0 for metric in planning)
    assert not any("episodes per hour" in metric for metric in rows)


@pytest.mark.slow
def test_multirun_sweeps_render_jobs(tmp_path: Path) -> None:
    result = subprocess.run(
        [
            str(SCRIPT),
            "render",
            "-m",
            "seed=1,2",
            "heap=4",
            "sim.camera.width=160",
            "sim.camera.height=120",
            f"hydra.sweep.dir={tmp_path}",
        ],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert result.returncode == 0, result.stderr
    assert len(list(tmp_path.glob("*/scene.json"))) == 2


@pytest.mark.slow
def test_wheel_ships_configs_and_runs_in_another_virtualenv(tmp_path: Path) -> None:
    wheels = tmp_path / "wheels"
    subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(wheels), str(REPO)],
        check=True,
        capture_output=True,
        timeout=600,
    )
    wheel = next(wheels.glob("mssearch-*.whl"))
    names = zipfile.ZipFile(wheel).namelist()
    for config in (
        "mssearch/conf/config.yaml",
        "mssearch/conf/setup/4.yaml",
        "mssearch/conf/sim/default.yaml",
        "mssearch/conf/objects/urdf_dir.yaml",
    ):
        assert config in names
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True, timeout=300)
    # The dependencies come from this environment (no second multi-GB install); mssearch itself from the wheel.
    site = next((venv / "lib").glob("python3*/site-packages"))
    (site / "deps.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    subprocess.run(
        [str(venv / "bin" / "python"), "-m", "pip", "install", "-q", "--no-deps", "--no-index", str(wheel)],
        check=True,
        capture_output=True,
        timeout=600,
    )
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    result = subprocess.run(
        [
            str(venv / "bin" / "python"),
            "-c",
            "import mssearch.cli, sys; print(mssearch.cli.__file__); "
            "sys.exit(mssearch.cli.main(['render', 'heap=3', 'sim.camera.width=160', 'sim.camera.height=120']))",
        ],
        cwd=elsewhere,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert result.returncode == 0, result.stderr
    assert str(venv) in result.stdout
    assert list((elsewhere / "outputs" / "render").glob("*/*/scene.json"))


@pytest.mark.slow
def test_eval_setup_1_end_to_end(tmp_path: Path) -> None:
    result = subprocess.run(
        [
            str(SCRIPT),
            "eval",
            "--setup",
            "1",
            "--heap",
            "10",
            "eval.episodes=3",
            "eval.progress=false",
            f"hydra.run.dir={tmp_path}",
        ],
        capture_output=True,
        text=True,
        timeout=900,
    )
    assert result.returncode == 0, result.stderr
    records = [json.loads(line) for line in (tmp_path / "episodes.jsonl").read_text().splitlines()]
    assert len(records) == 3 and {r["setup"] for r in records} == {1} and {r["heap"] for r in records} == {10}
    for name in (
        "summary.csv",
        "summary.md",
        "success_vs_actions.csv",
        "success_vs_actions.md",
        "success_vs_actions.png",
    ):
        assert (tmp_path / name).stat().st_size > 0


@pytest.mark.slow
def test_bench_push_prints_its_figures(tmp_path: Path) -> None:
    _, rows = _bench(tmp_path, "push", "bench.repeats=1", "push_env.heap=5")
    for metric in (
        "push env steps/s, 1 worker(s)",
        "push env steps/s, 2 worker(s)",
        "SAC update, batch 256",
        "learned push planning per push, 1 thread",
    ):
        assert rows[metric]["value"] > 0


@pytest.mark.slow
@pytest.mark.parametrize("launcher", ["joblib", "submitit_local"])
def test_an_eval_sweep_writes_the_merged_report_and_resumes(tmp_path: Path, launcher: str) -> None:
    command = [
        str(SCRIPT),
        "eval",
        "-m",
        "setup=1,2",
        "heap=5",
        "eval.episodes=2",
        "eval.progress=false",
        f"hydra/launcher={launcher}",
        f"hydra.sweep.dir={tmp_path}",
    ]
    first = subprocess.run(command, capture_output=True, text=True, timeout=900)
    assert first.returncode == 0, first.stderr
    table1 = (tmp_path / "report" / "table1.csv").read_text().splitlines()
    assert len(table1) == 3 and table1[1].startswith("1,5,2,") and table1[2].startswith("2,5,2,")
    assert (tmp_path / "report" / "success_vs_actions_heap5.png").is_file()
    records = {path.parent.name: path.read_text() for path in tmp_path.glob("*/episodes.jsonl")}
    assert len(records) == 2 and all(len(text.splitlines()) == 2 for text in records.values())
    # Run it again, as after an interruption: the finished episodes are not run again.
    (tmp_path / "report" / "table1.csv").unlink()
    again = subprocess.run(command, capture_output=True, text=True, timeout=900)
    assert again.returncode == 0, again.stderr
    assert {path.parent.name: path.read_text() for path in tmp_path.glob("*/episodes.jsonl")} == records
    assert (tmp_path / "report" / "table1.csv").is_file()


@pytest.mark.slow
def test_bench_sweep_runs_the_eight_jobs_and_projects_the_full_sweep(tmp_path: Path) -> None:
    _, rows = _bench(tmp_path, "sweep", "bench.sweep_episodes=1")
    per_hour = rows["sweep episodes per hour, setups 1-4 x heaps 10/20"]["value"]
    assert rows["full 8 x 100 sweep, projected wall time"]["value"] == pytest.approx(800 / per_hour * 60)
    assert len(list((tmp_path / "sweep").glob("*/episodes.jsonl"))) == 8
    assert (tmp_path / "sweep" / "report" / "report.md").is_file()
