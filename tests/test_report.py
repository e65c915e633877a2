"""The merged report (``mssearch report``): tables by hand, configurations kept apart, provenance checks."""

from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path

import pandas as pd
import pytest

from mssearch.cli import experiment_for
from mssearch.config import ConfigError
from mssearch.eval.evaluator import check_folder
from mssearch.eval.merged import build_report, collect, merge
from mssearch.eval.provenance import comparable_config, config_id, differing_keys, write_provenance
from mssearch.eval.records import RECORDS, ActionRecord, EpisodeRecord
from tests.test_eval import _action, _record

CONFIG = {"sim.time_step": 0.004, "fsp.distance": 0.1, "setup.id": 1, "heap": 10, "asp.grasp_threshold": 0.25}


def _folder(root: Path, name: str, records: list[EpisodeRecord], config: dict | None = None) -> Path:
    folder = root / name
    folder.mkdir(parents=True)
    (folder / RECORDS).write_text("".join(json.dumps(record.to_dict()) + "\n" for record in records))
    if config is not None:
        stamp = {"config_id": config_id(config), "git_commit": "abc", "config": config, "checkpoints": {}}
        write_provenance(folder, stamp)
    return folder


def _heap(record: EpisodeRecord, heap: int) -> EpisodeRecord:
    return replace(record, heap=heap)


SETUP1 = [
    _record(1, 1, True, ["grasp"]),
    _record(2, 1, True, ["push", "push", "grasp"]),
    _record(3, 1, False, ["push"]),
    _record(4, 1, True, ["grasp"] * 18),
]
SETUP2 = [_record(1, 2, True, ["push", "grasp"]), _record(2, 2, False, ["push"] * 25)]


def test_report_tables_equal_hand_computed_values(tmp_path: Path) -> None:
    _folder(tmp_path / "sweep", "setup1_heap10_0", SETUP1, {**CONFIG})
    _folder(tmp_path / "sweep", "setup2_heap10_1", SETUP2, {**CONFIG, "setup.id": 2})
    report = build_report([tmp_path / "sweep"], tmp_path / "out")
    table1 = pd.read_csv(tmp_path / "out" / "table1.csv").set_index("setup")
    # setup 1: successes after 1, 3 and 18 actions of 4 episodes; setup 2: one success after 2 actions of 2.
    std = pd.Series([1, 3, 18]).std(ddof=1)
    assert table1.loc[1, "actions (successes), mean ± std"] == f"{22 / 3:.2f} ± {std:.2f}"
    assert table1.loc[1, "success ≤ 17 [95% CI]"].startswith("50% [")
    assert table1.loc[1, "success ≤ 25 [95% CI]"].startswith("75% [")
    assert table1.loc[2, "actions (successes), mean ± std"] == "2.00"
    assert table1.loc[1, "paper mean ± std"] == "6.86 ± 4.22" and table1.loc[2, "paper mean ± std"] == "6.59 ± 6.24"
    table3 = pd.read_csv(tmp_path / "out" / "table3.csv").set_index("setup")
    assert table3.loc[1, "grasps"] == f"{20 / 23:.1%}" and table3.loc[1, "pushes"] == f"{3 / 23:.1%}"
    assert table3.loc[2, "pushes"] == f"{26 / 27:.1%}"
    curves = pd.read_csv(tmp_path / "out" / "success_vs_actions.csv")
    setup2 = curves[curves["setup"] == 2].set_index("k")["success_rate"]
    assert setup2[1] == 0.0 and setup2[2] == 0.5 and setup2[25] == 0.5
    assert (tmp_path / "out" / "success_vs_actions_heap10.png").stat().st_size > 0
    text = report.read_text()
    assert "Differing configurations" not in text and "Table III" in text and "abc" in text


def test_one_png_per_heap(tmp_path: Path) -> None:
    records = SETUP1 + [_heap(record, 20) for record in SETUP1]
    _folder(tmp_path, "run", records, CONFIG)
    build_report([tmp_path / "run"], tmp_path / "out")
    assert {path.name for path in (tmp_path / "out").glob("*.png")} == {
        "success_vs_actions_heap10.png",
        "success_vs_actions_heap20.png",
    }


def test_differing_configurations_are_reported_and_kept_apart(tmp_path: Path) -> None:
    _folder(tmp_path, "a", SETUP1, CONFIG)
    _folder(tmp_path, "b", SETUP1, {**CONFIG, "sim.time_step": 0.002})
    text = build_report([tmp_path / "a", tmp_path / "b"], tmp_path / "out").read_text()
    assert "Differing configurations" in text and "sim.time_step=0.004" in text and "sim.time_step=0.002" in text
    table1 = pd.read_csv(tmp_path / "out" / "table1.csv")
    assert sorted(table1["config"]) == ["A", "B"] and list(table1["episodes"]) == [4, 4]


def test_a_setup_specific_setting_is_not_a_difference() -> None:
    heuristic = {**CONFIG}
    learned = {key: value for key, value in CONFIG.items() if key != "asp.grasp_threshold"} | {"setup.id": 3}
    assert differing_keys([heuristic, learned]) == []
    assert differing_keys([heuristic, {**heuristic, "asp.grasp_threshold": 0.5}]) == ["asp.grasp_threshold"]


def test_a_seed_recorded_twice_counts_once(tmp_path: Path) -> None:
    _folder(tmp_path, "a", SETUP1, CONFIG)
    _folder(tmp_path, "b", SETUP1[:2], CONFIG)
    records, descriptions, duplicates = merge(collect([tmp_path]))
    assert len(records) == 4 and duplicates == 2 and descriptions == {}


def test_records_without_provenance_are_kept_apart_from_recorded_ones(tmp_path: Path) -> None:
    _folder(tmp_path, "a", SETUP1, CONFIG)
    _folder(tmp_path, "old", SETUP1)
    records, descriptions, _ = merge(collect([tmp_path]))
    assert len(records) == 8 and len(descriptions) == 2
    assert any("not recorded" in description for description in descriptions.values())


def test_bad_report_paths_are_one_line_errors(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="does not exist"):
        collect([tmp_path / "missing"])
    with pytest.raises(ConfigError, match="holds no episodes.jsonl"):
        collect([tmp_path])


def test_report_command_errors_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    from mssearch.cli import main

    assert main(["report", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip()
    assert "holds no episodes.jsonl" in err and "\n" not in err


def test_the_commits_come_from_the_records_when_they_carry_them(tmp_path: Path) -> None:
    # A resumed run rewrites provenance.json with its commit ("abc"); its records keep the ones that wrote them.
    records = [replace(SETUP1[0], git_commit="1111"), replace(SETUP1[1], git_commit="2222"), SETUP1[2]]
    _folder(tmp_path / "sweep", "setup1_heap10_0", records, CONFIG)
    report = build_report([tmp_path / "sweep"], tmp_path / "out").read_text()
    assert "git commit(s): 1111, 2222, abc." in report
    runs = pd.read_csv(tmp_path / "out" / "runs.csv")
    assert runs["git commit"].tolist() == ["1111, 2222, abc"]


def test_records_of_a_dirty_tree_are_marked_with_their_diff(tmp_path: Path) -> None:
    dirty = "f" * 40 + "-dirty-0123456789ab"
    records = [replace(SETUP1[0], git_commit=dirty), replace(SETUP1[1], git_commit="1111"), SETUP1[2]]
    _folder(tmp_path / "sweep", "setup1_heap10_0", records, CONFIG)
    report = build_report([tmp_path / "sweep"], tmp_path / "out").read_text()
    assert "**Uncommitted changes: 1 of the 3 records" in report and "ffffffffffff-dirty-0123456789ab" in report
    clean = [replace(record, git_commit="1111") for record in SETUP1]
    _folder(tmp_path / "clean", "setup1_heap10_0", clean, CONFIG)
    assert "Uncommitted" not in build_report([tmp_path / "clean"], tmp_path / "out2").read_text()


def test_a_dirty_tree_is_stamped_with_the_hash_of_its_diff(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Two different uncommitted changes give two different stamps on the same commit; committing gives the bare
    commit."""
    import subprocess

    from mssearch.eval import provenance

    repo = tmp_path / "repo"
    module = repo / "mssearch" / "eval" / "provenance.py"
    module.parent.mkdir(parents=True)
    (repo / "pyproject.toml").write_text("")
    module.write_text("a = 1\n")

    def git(*args: str) -> None:
        subprocess.run(["git", "-C", str(repo), *args], check=True, capture_output=True)

    git("init", "-q")
    git("-c", "user.email=t@t", "-c", "user.name=t", "commit", "-qam", "x", "--allow-empty")
    git("add", ".")
    git("-c", "user.email=t@t", "-c", "user.name=t", "commit", "-qm", "y")
    monkeypatch.setattr(provenance, "__file__", str(module))
    clean = provenance.git_commit()
    module.write_text("a = 2\n")
    one = provenance.git_commit()
    module.write_text("a = 3\n")
    two = provenance.git_commit()
    assert len(clean) == 40 and one.startswith(clean + "-dirty-") and two.startswith(clean + "-dirty-")
    assert one != two and len(one) == len(clean) + len("-dirty-") + 12


def test_report_command_writes_the_report(tmp_path: Path) -> None:
    from mssearch.cli import main

    _folder(tmp_path, "run", SETUP1, CONFIG)
    assert main(["report", str(tmp_path / "run"), f"hydra.run.dir={tmp_path / 'out'}"]) == 0
    assert "Table I" in (tmp_path / "out" / "report.md").read_text()


def test_the_evaluator_refuses_records_of_another_configuration(tmp_path: Path) -> None:
    comparable = comparable_config(experiment_for(["command=eval"]))
    stamp = {"config_id": config_id(comparable), "config": comparable}
    _folder(tmp_path, "run", SETUP1, {**comparable, "fsp.distance": 0.2})
    with pytest.raises(ConfigError, match="differs in: fsp.distance"):
        check_folder(tmp_path / "run", stamp)
    check_folder(tmp_path / "fresh", stamp)  # an empty folder is fine


def test_the_comparable_config_ignores_what_does_not_change_an_episode() -> None:
    base = ["command=eval"]
    plain = comparable_config(experiment_for(base))
    other = experiment_for([*base, "eval.episodes=7", "eval.workers=3", "eval.threads=2", "sim.gui=true"])
    assert comparable_config(other) == plain
    changed = experiment_for([*base, "eval.max_actions=17"])
    assert config_id(comparable_config(changed)) != config_id(plain)
    # The learned push (setup 2) reads fsp.distance, no other FSP setting; the FSP (setup 1) reads them all.
    two = ["command=eval", "setup='2'"]
    assert comparable_config(experiment_for([*two, "fsp.behind=0.05"])) == comparable_config(experiment_for(two))
    assert comparable_config(experiment_for([*two, "fsp.distance=0.05"])) != comparable_config(experiment_for(two))
    assert comparable_config(experiment_for([*base, "fsp.behind=0.05"])) != plain


def test_the_object_set_is_compared_by_its_content_not_its_path(tmp_path: Path) -> None:
    """The same URDF objects in two folders (two machines' paths) give the same config id; other objects do not."""
    import shutil

    from mssearch.sim.client import DATA_PATH

    def config_of(names: list[str], folder: str) -> str:
        for name in names:
            shutil.copytree(DATA_PATH / "random_urdfs" / name, tmp_path / folder / name)
        overrides = ["command=eval", "heap=2", "objects=urdf_dir", f"objects.root={tmp_path / folder}"]
        return config_id(comparable_config(experiment_for(overrides)))

    here, there = config_of(["000", "001", "002"], "here"), config_of(["000", "001", "002"], "there")
    assert here == there != config_of(["000", "001", "003"], "other")


def test_a_learned_setups_configuration_holds_its_checkpoints_hash() -> None:
    learned = experiment_for(["command=eval", "setup='2'"])
    assert "push.checkpoint.sha256" in comparable_config(learned)
    assert "push.checkpoint.sha256" not in comparable_config(experiment_for(["command=eval"]))  # setup 1: the FSP


def test_success_by_target_kind_and_the_kinds_never_retrieved(tmp_path: Path) -> None:
    """Per kind: episodes, success within 17 over all setups, per setup successes/episodes; a success after 18
    actions does not count; a kind no episode retrieved is named with its share of the episodes."""
    records = [
        replace(_record(1, 1, True, ["grasp"]), target="apple"),
        replace(_record(2, 1, True, ["grasp"] * 18), target="apple"),
        replace(_record(3, 1, False, ["push"]), target="tuna_fish_can"),
        replace(_record(1, 2, True, ["push", "grasp"]), target="apple"),
        replace(_record(2, 2, False, ["push"] * 25), target="tuna_fish_can"),
    ]
    _folder(tmp_path / "sweep", "setup1_heap10_0", records[:3], {**CONFIG})
    _folder(tmp_path / "sweep", "setup2_heap10_1", records[3:], {**CONFIG, "setup.id": 2})
    text = build_report([tmp_path / "sweep"], tmp_path / "out").read_text()
    targets = pd.read_csv(tmp_path / "out" / "targets.csv").set_index("target")
    assert list(targets.index) == ["tuna_fish_can", "apple"]  # hardest first
    assert targets.loc["apple", "episodes"] == 3 and targets.loc["apple", "success ≤ 17"] == pytest.approx(2 / 3)
    assert targets.loc["apple", "setup 1"] == "1/2" and targets.loc["apple", "setup 2"] == "1/1"
    assert targets.loc["tuna_fish_can", "setup 1"] == "0/1" and targets.loc["tuna_fish_can", "success ≤ 17"] == 0
    assert "No episode retrieved tuna_fish_can: 2 of 5 episodes (40%)" in text


def test_paired_comparisons_count_the_heaps_only_one_setup_retrieved() -> None:
    from mssearch.eval.report import detectable_difference, mcnemar_p, paired

    first = [_record(seed, 1, seed in (1, 2), ["grasp"]) for seed in range(1, 6)]
    second = [_record(seed, 2, seed in (2, 3, 4), ["grasp"]) for seed in range(1, 7)]  # seed 6: only setup 2 ran it
    late = [_record(7, 1, True, ["push"] * 18 + ["grasp"]), _record(7, 2, True, ["grasp"])]  # 19 actions: not within 17
    rows = paired([*first, *second, *late]).to_dict("records")
    assert len(rows) == 1
    row = rows[0]
    assert (row["first"], row["second"], row["heaps"]) == ("setup 1", "setup 2", 6)
    assert (row["first_within_17"], row["second_within_17"], row["up"], row["down"]) == (2, 4, 3, 1)
    assert row["mcnemar_p"] == pytest.approx(mcnemar_p(3, 1)) == pytest.approx(2 * (1 + 4) / 16)
    # Exact binomial tails: 0 vs 6 discordant heaps is p = 2 / 64; none at all, 1.
    assert mcnemar_p(0, 6) == pytest.approx(1 / 32) and mcnemar_p(0, 0) == 1.0 and mcnemar_p(4, 4) == 1.0
    # What those heaps could detect: Connor's formula at the observed 4 of 6 discordant.
    assert row["detectable_points"] == pytest.approx(100 * detectable_difference(6, 4 / 6))


def test_the_detectable_difference_shrinks_with_the_square_root_of_the_heaps() -> None:
    """At 22% discordant heaps: about 13 points at 100 heaps, 8 at 300, 5 at 700 (docs/benchmark.md), and each
    solves Connor's sample size formula for its heaps."""
    from mssearch.eval.report import detectable_difference

    values = {heaps: detectable_difference(heaps, 0.22) for heaps in (100, 300, 700)}
    assert [round(100 * values[h]) for h in (100, 300, 700)] == [13, 8, 5]
    for heaps, d in values.items():
        needed = (1.959964 * 0.22**0.5 + 0.841621 * (0.22 - d**2) ** 0.5) ** 2 / d**2
        assert needed == pytest.approx(heaps, rel=1e-6)
    assert math.isnan(detectable_difference(100, 0.0))


def test_the_destinations_table_counts_what_ended_beside_them() -> None:
    from mssearch.eval.merged import destinations

    def grasp(is_target: bool, delivered: bool, lifted: bool = True) -> ActionRecord:
        return _action("grasp", is_target=is_target, lifted=lifted, delivered=delivered)

    record = _record(1, 1, False, [])
    record.actions = [grasp(False, True), grasp(False, False), grasp(False, False, lifted=False), grasp(True, False)]
    row = destinations([record]).to_dict("records")[0]
    assert (row["occluders lifted"], row["beside the secondary bin"]) == (2, 1)
    assert (row["targets lifted"], row["outside the drop region"]) == (1, 1)
