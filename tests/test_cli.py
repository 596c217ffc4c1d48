"""The command line as a user meets it: exit codes, JSON outputs, live ticks, errors on stderr."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from afi_bt.cli import main
from afi_bt.treefile import shipped_trees

BAD_TREE = """\
afi_tree: 1
plugins:
  robot: {kind: robot, type: sim_piper}
tree:
  behaviour: TrapMonitr
"""


def test_plugins_json_lists_all_six_kinds_with_the_builtins(capsys):
    assert main(["plugins", "--json"]) == 0
    listing = json.loads(capsys.readouterr().out)
    assert set(listing) == {"vla", "subfield", "perception", "decomposer", "robot", "kinematics"}
    names = {kind: {p["name"] for p in plugins} for kind, plugins in listing.items()}
    assert {"afi_flow", "sim_expert"} <= names["vla"]
    assert {"target_guidance", "obstacle_avoidance", "avoid_region"} <= names["subfield"]
    assert names["robot"] >= {"sim_piper"} and names["kinematics"] >= {"piper"}
    assert names["perception"] >= {"sim_segmentation"} and names["decomposer"] >= {"rule_based"}


def test_every_shipped_tree_validates(capsys):
    paths = [str(p) for p in shipped_trees().values()]
    assert main(["validate", *paths]) == 0, capsys.readouterr().err


def test_a_malformed_tree_exits_2_with_file_line_and_the_valid_choices(tmp_path: Path, capsys):
    bad = tmp_path / "bad.yaml"
    bad.write_text(BAD_TREE)
    assert main(["validate", str(bad)]) == 2
    err = capsys.readouterr().err
    assert f"{bad.name}:5:" in err and "TrapMonitr" in err and "did you mean: TrapMonitor" in err


def test_run_with_an_unknown_override_is_bad_input(capsys):
    assert main(["run", "expert", "--set", "plugins.nope.params.x=1", "--quiet"]) == 2
    assert "nope" in capsys.readouterr().err


def test_decompose_prints_the_stages(capsys):
    assert main(["decompose", "Remove the lid from the pot. Avoid the black cup.", "--json"]) == 0
    stages = json.loads(capsys.readouterr().out)
    assert [s["target"] for s in stages] == ["lid", "platter"] and stages[0]["avoid"] == ["black cup"]


def test_run_expert_ends_with_a_json_verdict_from_the_simulator(tmp_path: Path, capsys):
    code = main(
        ["run", "expert", "--task", "place_carrot", "--condition", "id", "--json", "--out", str(tmp_path)]
    )
    assert code == 0
    captured = capsys.readouterr()
    result = json.loads(captured.out.strip().splitlines()[-1])
    assert result["success"] is True and result["judged_by"] == "simulator"
    assert result["steps"] > 10 and Path(result["run_dir"], "ticks.jsonl").exists()
    assert "ExecuteVLA" in captured.err or "Expert" in captured.err  # the live ticks go to stderr with --json
    assert main(["replay", result["run_dir"]]) == 0
    assert "Expert" in capsys.readouterr().out


def test_report_of_a_folder_that_is_no_run_is_bad_input(tmp_path: Path, capsys):
    assert main(["report", str(tmp_path)]) == 2
    assert "not a run directory" in capsys.readouterr().err


@pytest.mark.parametrize("argv", [["eval", "--trials", "1"], ["run", "--seed", "x"]])
def test_bad_arguments_exit_2(argv, capsys):
    with pytest.raises(SystemExit) as info:
        main(argv)
    assert info.value.code == 2
