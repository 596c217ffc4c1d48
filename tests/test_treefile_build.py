"""Valid tree files load, merge their includes, build into py_trees nodes and tick as written."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import py_trees
import pytest
import tree_doubles as doubles
import yaml
from py_trees.common import Status

from afi_bt.treefile import (
    RateLimit,
    TickTimeout,
    TreeFileError,
    build_tree,
    load_tree,
    resolve_tree_path,
    shipped_trees,
    validate_files,
)

GOOD = Path(__file__).parent / "trees" / "good"


@pytest.fixture(scope="module")
def registry():
    return doubles.treefile_registry()


def load(path, registry):
    return load_tree(path, doubles.TREEFILE_BEHAVIOURS, registry)


def write(tmp_path: Path, name: str, text: str) -> Path:
    path = tmp_path / name
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    return path


def by_name(root: py_trees.behaviour.Behaviour) -> dict[str, py_trees.behaviour.Behaviour]:
    return {node.name: node for node in root.iterate()}


def test_loading_validates_without_building_any_plugin(registry):
    doubles.CREATED.clear()
    definition = load(GOOD / "all_nodes.yaml", registry)
    assert doubles.CREATED == []
    assert definition.name == "all_nodes"  # the file stem
    assert definition.episode == {"robot": "robot", "max_steps": 50, "seed": 7}
    assert {pid: (p.kind, p.type) for pid, p in definition.plugins.items()} == {
        "vla": ("vla", "fake_vla"),
        "target": ("subfield", "fake_target"),
        "robot": ("robot", "fake_robot"),
    }
    assert definition.plugins["vla"].config.noise_std == 0.5
    main = definition.find_nodes("Main")[0]
    assert (main.kind, main.config.memory, len(main.children)) == ("sequence", True, 10)
    assert main.pos.line == 18 and main.pos.column == 9


def test_every_composite_and_decorator_builds_and_ticks(registry):
    built = build_tree(load(GOOD / "all_nodes.yaml", registry))
    assert doubles.CREATED[-3:] == ["FakeVLA", "FakeSubfield", "FakeRobot"]
    assert built.context.control_period_s == pytest.approx(1 / 20.0)  # from the robot's control_rate_hz
    nodes = by_name(built.root)
    kinds = {name: type(node).__name__ for name, node in nodes.items()}
    assert kinds["Everything"] == "Parallel" and kinds["Main"] == "Sequence" and kinds["Side"] == "Selector"
    assert (
        kinds["Rate Limit"] == "RateLimit"
        and kinds["Timeout"] == "TickTimeout"
        and kinds["Oneshot"] == "OneShot"
    )
    assert nodes["Rate Limit"].period_ticks == 4  # 5 Hz at 20 Hz ticks
    for _ in range(4):
        built.root.tick_once()
    assert built.root.status == Status.RUNNING
    # Main (memory) needs 3 ticks to reach Background (retry: 1 failure, repeat: 2 successes), then stays there.
    ticks = {
        name: node.ticks
        for name, node in nodes.items()
        if hasattr(node, "ticks") and isinstance(node.ticks, int)
    }
    assert ticks["Fails"] == 1 and nodes["Inverter"].status == Status.SUCCESS
    assert ticks["Flaky"] == 2 and nodes["Retry"].status == Status.SUCCESS
    assert ticks["Twice"] == 2 and nodes["Repeat"].status == Status.SUCCESS
    assert ticks["Quick"] == ticks["Once"] == ticks["Slow"] == ticks["F2S"] == ticks["R2S"] == 1
    assert ticks["Background"] == 2 and nodes["Success Is Running"].status == Status.RUNNING
    assert (
        nodes["Failure Is Success"].status == Status.SUCCESS
        and nodes["Running Is Success"].status == Status.SUCCESS
    )
    # Side: running->failure, success->failure, failure->running: RUNNING every tick.
    assert ticks["R2F"] == ticks["S2F"] == ticks["F2R"] == 4 and nodes["Side"].status == Status.RUNNING
    # Both succeeded on tick 1 (success_on_one); the synchronised outer parallel skips it from then on.
    assert ticks["P1"] == ticks["P2"] == 1 and nodes["Both"].status == Status.SUCCESS
    # The debugger finds each node's source line.
    slow = built.sources[nodes["Slow"].id].pos
    assert (slow.line, slow.column) == (40, 24)


def test_rate_limit_ticks_its_child_every_period_and_holds_its_status():
    child = doubles.CountTicks("child", doubles.CountTicksParams(status="running"))
    limit = RateLimit("limit", child, period_ticks=3)
    statuses = []
    for _ in range(7):
        limit.tick_once()
        statuses.append((child.ticks, limit.status))
    assert [t for t, _ in statuses] == [1, 1, 1, 2, 2, 2, 3]
    assert all(s == Status.RUNNING for _, s in statuses)
    # A finished child's SUCCESS is held too, and the child is ticked again at the next period.
    done = doubles.CountTicks("done")
    limit = RateLimit("limit2", done, period_ticks=2)
    seen = []
    for _ in range(5):
        limit.tick_once()
        seen.append((done.ticks, limit.status))
    assert seen == [
        (1, Status.SUCCESS),
        (1, Status.SUCCESS),
        (2, Status.SUCCESS),
        (2, Status.SUCCESS),
        (3, Status.SUCCESS),
    ]


def test_rate_limit_ticks_at_once_after_being_interrupted():
    child = doubles.CountTicks("child", doubles.CountTicksParams(status="running"))
    limit = RateLimit("limit", child, period_ticks=5)
    limit.tick_once()
    limit.tick_once()
    assert child.ticks == 1
    limit.stop(Status.INVALID)  # a higher priority took over
    assert child.status == Status.INVALID
    limit.tick_once()
    assert child.ticks == 2


def test_rate_hz_is_converted_at_the_trees_control_period(tmp_path, registry):
    path = write(
        tmp_path,
        "rate.yaml",
        """afi_tree: 1
episode: {control_period_s: 0.1}
tree:
  rate_limit:
    rate_hz: 2.0
    child: {behaviour: CountTicks, name: SAF}
""",
    )
    built = build_tree(load(path, registry))
    assert built.root.period_ticks == 5
    for _ in range(10):
        built.root.tick_once()
    assert by_name(built.root)["SAF"].ticks == 2  # ticks 1 and 6 of 10: 2 Hz at 10 Hz


def test_timeout_counts_control_ticks(tmp_path, registry):
    path = write(
        tmp_path,
        "timeout.yaml",
        """afi_tree: 1
episode: {control_period_s: 0.1}
tree:
  timeout:
    duration_s: 0.3
    child: {behaviour: CountTicks, name: Slow, params: {status: running}}
""",
    )
    built = build_tree(load(path, registry))
    assert isinstance(built.root, TickTimeout) and built.root.max_ticks == 3
    got = []
    for _ in range(3):
        built.root.tick_once()
        got.append(built.root.status)
    assert got == [Status.RUNNING, Status.RUNNING, Status.FAILURE]
    assert by_name(built.root)["Slow"].status == Status.INVALID


def test_remap_rewires_two_behaviours_through_the_blackboard(registry):
    built = build_tree(load(GOOD / "remap.yaml", registry))
    built.root.tick_once()
    nodes = by_name(built.root)
    assert nodes["Reader"].seen == [4.5]
    assert nodes["Unwired"].seen == [None]  # still on the default key /afi/inp, which nobody wrote
    assert built.root.status == Status.FAILURE
    storage = py_trees.blackboard.Blackboard.storage
    assert storage["/test/wire"] == 4.5 and "/afi/out" not in storage


def test_include_inlines_subtrees_and_merges_plugins(registry):
    definition = load(GOOD / "include_main.yaml", registry)
    assert definition.name == "composed"
    assert set(definition.plugins) == {"vla", "target", "obstacles"}
    assert definition.plugins["target"].config.sigma_m == 0.1
    assert definition.includes == {"intervene": GOOD / "parts" / "intervene.yaml"}
    assert [p.name for p in definition.files] == ["include_main.yaml", "intervene.yaml", "recover.yaml"]
    root = definition.root
    assert [c.name for c in root.children] == ["Intervene", "Recover by path", "Drive"]
    intervene, recover, _ = root.children
    assert intervene.subtree == "intervene" and recover.subtree == "parts/recover"
    detect = intervene.children[0]
    assert detect.pos.file.endswith("parts/intervene.yaml") and (detect.pos.line, detect.pos.column) == (
        10,
        9,
    )
    built = build_tree(definition)
    built.root.tick_once()
    assert built.root.status == Status.SUCCESS
    assert by_name(built.root)["Probe"].feedback_message == "vla FakeVLA, 1 subfield(s)"


def test_a_fragment_may_use_its_includers_plugins_but_then_does_not_validate_alone(registry):
    errors = validate_files([GOOD / "parts" / "recover.yaml"], doubles.TREEFILE_BEHAVIOURS, registry)
    assert [(e.key, e.choices) for e in errors] == [("vla", ())]


def test_the_same_file_included_twice_is_read_once_and_merges(tmp_path, registry):
    write(
        tmp_path,
        "part.yaml",
        "afi_tree: 1\nplugins:\n  vla: {kind: vla, type: fake_vla}\ntree: {behaviour: UsePlugins}\n",
    )
    write(tmp_path, "mid.yaml", "afi_tree: 1\ninclude: {p: part.yaml}\ntree: {subtree: p, name: Mid}\n")
    main = write(
        tmp_path,
        "main.yaml",
        """afi_tree: 1
include: {a: part, b: mid.yaml}
tree:
  sequence:
    children:
      - subtree: a
      - subtree: b
      - subtree: part.yaml
        name: Third
""",
    )
    definition = load(main, registry)
    assert [c.name for c in definition.root.children] == ["UsePlugins", "Mid", "Third"]
    # Each inlined copy is its own node.
    assert len({id(c) for c in definition.root.children}) == 3
    built = build_tree(definition)
    built.root.tick_once()
    assert built.root.status == Status.SUCCESS


def test_shipped_tree_names_resolve_and_unknown_names_list_them():
    shipped = shipped_trees()
    if "afi" not in shipped:
        pytest.skip("trees/afi.yaml is not shipped yet")
    assert resolve_tree_path("afi") == shipped["afi"]
    assert resolve_tree_path("afi.yaml") == shipped["afi"]
    with pytest.raises(TreeFileError) as info:
        resolve_tree_path("afx")
    (error,) = info.value.errors
    assert error.choices[0] == "afi"
    assert "neither a file nor a shipped tree" in error.message


def test_a_plugin_factory_failure_points_at_the_plugin(tmp_path, registry):
    path = write(
        tmp_path,
        "broken.yaml",
        "afi_tree: 1\nplugins:\n  vla: {kind: vla, type: broken_vla}\ntree: {behaviour: CountTicks}\n",
    )
    definition = load(path, registry)
    with pytest.raises(TreeFileError) as info:
        build_tree(definition)
    (error,) = info.value.errors
    assert (error.line, error.column, error.key) == (3, 3, "vla")
    assert "does not exist" in error.message


def test_yaml_anchors_and_merge_keys_work(tmp_path, registry):
    path = write(
        tmp_path,
        "anchors.yaml",
        """afi_tree: 1
tree:
  sequence:
    children:
      - &slow {behaviour: Checked, name: A, params: {radius_m: 0.2, mode: slow}}
      - <<: *slow
        name: B
""",
    )
    definition = load(path, registry)
    a, b = definition.root.children
    assert (a.name, b.name) == ("A", "B")
    assert b.config.radius_m == 0.2 and b.config.mode == "slow"


def test_loading_imports_no_torch():
    code = (
        "import sys; sys.path.insert(0, 'tests'); import tree_doubles as doubles\n"
        "from afi_bt.treefile import load_tree, validate_files, shipped_trees\n"
        "load_tree('tests/trees/good/include_main.yaml', doubles.TREEFILE_BEHAVIOURS, doubles.treefile_registry())\n"
        "validate_files(list(shipped_trees().values()))  # the real behaviours and installed plugins\n"
        "print('torch' in sys.modules)\n"
    )
    root = Path(__file__).parent.parent
    result = subprocess.run(
        [sys.executable, "-c", code], cwd=root, capture_output=True, text=True, timeout=120
    )
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "False"


def test_shipped_trees_validate_against_the_real_behaviours_and_plugins():
    shipped = shipped_trees()
    if not shipped:
        pytest.skip("no shipped trees yet")
    errors = validate_files(list(shipped.values()))
    # Plugins that are not registered yet (their packages are being written) are the only tolerated errors.
    structural = [e for e in errors if not (e.key == "type" and e.message.startswith("unknown "))]
    assert structural == [], "\n".join(str(e) for e in structural)


def test_a_definition_dumps_to_a_self_contained_tree_file(tmp_path, registry):
    definition = load(GOOD / "include_main.yaml", registry)
    path = tmp_path / "dumped.yaml"
    path.write_text(yaml.safe_dump(definition.to_data(), sort_keys=False))
    again = load(path, registry)
    assert again.to_data() == definition.to_data()
    assert [n.name for n in again.nodes()] == [n.name for n in definition.nodes()]
    assert set(again.plugins) == {"vla", "target", "obstacles"} and again.includes == {}


def test_timeout_on_the_wall_clock_is_py_trees_timeout(tmp_path, registry):
    path = write(
        tmp_path,
        "wall.yaml",
        "afi_tree: 1\ntree:\n  timeout: {duration_s: 2.5, clock: wall, child: {behaviour: CountTicks}}\n",
    )
    root = build_tree(load(path, registry)).root
    assert type(root) is py_trees.decorators.Timeout and root.duration == 2.5


def _params_by_behaviour(tree: str) -> dict[str, dict]:
    definition = load_tree(resolve_tree_path(tree))
    return {n.behaviour: dict(n.params) for n in definition.nodes() if n.kind == "behaviour" and n.behaviour}


# What each ablation is allowed to change against the AFI tree (everything else must be the same, or its
# figures would measure a different tree than the one they are compared with).
ABLATED = {
    "afi_no_rollback": {"Rollback"},
    "afi_fixed_step_30": {"TrapMonitor", "FixedStepTrigger"},
    "afi_fixed_step_60": {"TrapMonitor", "FixedStepTrigger"},
    "afi_fixed_step_90": {"TrapMonitor", "FixedStepTrigger"},
    "afi_ensemble": {"ProbeVLA"},
}


@pytest.mark.parametrize("ablation", sorted(ABLATED))
def test_ablation_trees_differ_from_afi_only_in_what_they_ablate(ablation: str) -> None:
    main = _params_by_behaviour("afi")
    other = _params_by_behaviour(f"ablations/{ablation}.yaml")
    for behaviour in (set(main) | set(other)) - ABLATED[ablation]:
        assert other.get(behaviour) == main.get(behaviour), (
            f"{ablation}: {behaviour} differs from the afi tree"
        )
