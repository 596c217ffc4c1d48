"""The malformed-tree corpus (tests/trees/bad/): every error is reported at the right line, key and choice."""

from __future__ import annotations

import io
from pathlib import Path

import pytest
import tree_doubles as doubles

from afi_bt.treefile import TreeError, TreeFileError, load_tree, validate_files, validate_main

BAD = Path(__file__).parent / "trees" / "bad"
GOOD = Path(__file__).parent / "trees" / "good"


@pytest.fixture(scope="module")
def registry():
    return doubles.treefile_registry()


def errors_of(name: str, registry) -> list[TreeError]:
    with pytest.raises(TreeFileError) as info:
        load_tree(BAD / name, doubles.TREEFILE_BEHAVIOURS, registry)
    return info.value.errors


# file, line, column, key, first choice (None: no choices expected), a fragment of the message.
# Lines and columns were counted by hand in the files (1-based).
CASES = [
    ("unknown_behaviour.yaml", 6, 20, "behaviour", "CountTicks", "unknown behaviour 'CountTick'"),
    ("unknown_node_type.yaml", 3, 3, "sequnce", "sequence", "unknown node type 'sequnce'"),
    ("unknown_param.yaml", 7, 11, "statsu", "status", "unknown parameter 'statsu'"),
    ("bad_param_value.yaml", 7, 28, "radius_m", None, "radius_m must be positive"),
    ("unknown_plugin_kind.yaml", 3, 15, "kind", "vla", "unknown plugin kind 'vl'"),
    ("unknown_plugin_type.yaml", 5, 11, "type", "fake_vla", "unknown vla plugin 'fake_vl'"),
    ("wrong_plugin_kind.yaml", 7, 17, "vla", "vla", "a subfield plugin; it needs a vla plugin"),
    ("missing_default_plugin.yaml", 5, 3, "vla", "policy", "'vla' (its default), which is not declared"),
    ("missing_version.yaml", 1, 1, "afi_tree", "1", "missing required key 'afi_tree'"),
    ("bad_version.yaml", 1, 11, "afi_tree", "1", "unknown tree format version 2"),
    ("unknown_top_key.yaml", 2, 1, "plugin", "plugins", "unknown top-level key 'plugin'"),
    ("bad_remap_port.yaml", 6, 17, "ot", "out", "has no port 'ot'"),
    ("missing_include.yaml", 3, 14, "intervene", None, "'no_such_file.yaml' not found"),
    ("cycle_self.yaml", 3, 7, "me", None, "include cycle"),
    ("syntax_error.yaml", 6, 6, None, None, "malformed YAML"),
    ("duplicate_key.yaml", 5, 3, "params", None, "duplicate key 'params' (first given at line 4)"),
    ("python_tag.yaml", 3, 14, None, None, "python/object/apply:os.system' is not allowed"),
    ("plugin_conflict.yaml", 5, 3, "vla", None, "plugin instance 'vla' is defined differently"),
    ("misplaced_children.yaml", 4, 3, "children", None, "'children' belongs inside the `sequence:` mapping"),
    ("bad_parallel.yaml", 5, 23, "selected", "Drive", "has no child named 'Drvie'"),
    ("unknown_subtree.yaml", 5, 12, "subtree", "intervene", "unknown subtree 'intervne'"),
    ("bad_episode.yaml", 6, 3, "max_step", "max_steps", "unknown parameter 'max_step'"),
    ("bad_episode_robot.yaml", 5, 10, "robot", "arm", "robot plugin instance 'rbot'"),
]


@pytest.mark.parametrize(
    ("name", "line", "column", "key", "choice", "fragment"), CASES, ids=[c[0] for c in CASES]
)
def test_bad_tree_reports_place_key_and_choice(name, line, column, key, choice, fragment, registry):
    errors = errors_of(name, registry)
    assert len(errors) == 1, [str(e) for e in errors]
    error = errors[0]
    assert error.file.endswith(name)
    assert (error.line, error.column) == (line, column), str(error)
    assert error.key == key, str(error)
    assert fragment in error.message, str(error)
    if choice is not None:
        assert error.choices and error.choices[0] == choice, str(error)


@pytest.mark.parametrize(
    ("name", "expected"),
    [
        # file: every (line, column, key, first choice) it must report, in order.
        ("bad_param_choice.yaml", [(7, 21, "radius_m", None), (8, 17, "mode", "fast")]),
        ("bad_plugin_param.yaml", [(7, 7, "noise_sdt", "noise_std"), (12, 18, "noise_std", None)]),
        ("missing_plugin_instance.yaml", [(8, 10, "vla", "vla_main"), (9, 30, "subfields", "target")]),
        ("missing_required_keys.yaml", [(3, 8, "type", None), (1, 1, "tree", None)]),
        ("wrong_yaml_type.yaml", [(3, 3, "plugins", None), (7, 7, "children", None)]),
        (
            "bad_decorator.yaml",
            [
                (6, 25, "period_ticks", None),
                (11, 11, "children", "child"),
                (10, 11, "child", None),
                (14, 11, "duration_s", None),
            ],
        ),
    ],
)
def test_all_errors_of_a_file_are_collected(name, expected, registry):
    errors = errors_of(name, registry)
    got = [(e.line, e.column, e.key, e.choices[0] if e.choices else None) for e in errors]
    assert got == expected, [str(e) for e in errors]


def test_include_cycle_names_every_file_and_points_at_the_closing_include(registry):
    (error,) = errors_of("cycle_a.yaml", registry)
    assert error.file.endswith("cycle_b.yaml")
    assert (error.line, error.column, error.key) == (3, 9, "back")
    assert error.message.index("cycle_a.yaml") < error.message.index("cycle_b.yaml")
    assert error.message.count("cycle_a.yaml") == 2


def test_plugin_conflict_names_both_files(registry):
    (error,) = errors_of("plugin_conflict.yaml", registry)
    assert "plugin_conflict.yaml:5:3" in error.message
    assert "plugin_conflict_part.yaml:3:3" in error.message


def test_the_included_part_alone_is_valid(registry):
    assert validate_files([BAD / "plugin_conflict_part.yaml"], doubles.TREEFILE_BEHAVIOURS, registry) == []


def test_error_format_is_file_line_column_message_key_choices():
    error = TreeError(
        "trees/x.yaml", 12, 9, "behaviour", "unknown behaviour 'TrapMonitr'", ("TrapMonitor", "Rollback")
    )
    assert (
        str(error)
        == "trees/x.yaml:12:9: unknown behaviour 'TrapMonitr' (key: behaviour); did you mean: TrapMonitor, Rollback"
    )
    many = TreeError("a.yaml", 1, 2, None, "bad", tuple(f"c{i}" for i in range(20)))
    assert str(many).endswith("c6, c7, ...")
    assert (
        str(TreeError("--set", 0, 0, "episode.x", "no such setting"))
        == "--set: no such setting (key: episode.x)"
    )


def test_a_string_where_a_node_belongs_hints_at_the_behaviour_form(tmp_path, registry):
    path = tmp_path / "t.yaml"
    path.write_text("afi_tree: 1\ntree:\n  sequence:\n    children:\n      - CountTicks\n")
    with pytest.raises(TreeFileError) as info:
        load_tree(path, doubles.TREEFILE_BEHAVIOURS, registry)
    (error,) = info.value.errors
    assert (error.line, error.column) == (5, 9)
    assert "write `behaviour: CountTicks`" in error.message


def test_empty_file_and_non_mapping_top_level(tmp_path, registry):
    empty = tmp_path / "empty.yaml"
    empty.write_text("# nothing\n")
    listed = tmp_path / "list.yaml"
    listed.write_text("- afi_tree: 1\n")
    errors = validate_files([empty, listed], doubles.TREEFILE_BEHAVIOURS, registry)
    assert ["empty" in e.message for e in errors] == [True, False]
    assert (errors[1].line, errors[1].column) == (1, 1)


def test_validate_main_prints_errors_and_returns_2(registry):
    out, err = io.StringIO(), io.StringIO()
    code = validate_main(
        [str(BAD / "unknown_*.yaml")], doubles.TREEFILE_BEHAVIOURS, registry, out=out, err=err
    )
    assert code == 2
    lines = err.getvalue().splitlines()
    assert len(lines) == 7  # seven unknown_*.yaml files, one error each
    assert any(
        line.endswith(
            "unknown_behaviour.yaml:6:20: unknown behaviour 'CountTick' (key: behaviour); did you mean: CountTicks, Checked, UsePlugins, ReadValue, WriteValue, ReturnStatus"
        )
        for line in lines
    )
    assert out.getvalue() == ""


def test_validate_main_accepts_globs_and_returns_0_when_valid(registry):
    out, err = io.StringIO(), io.StringIO()
    code = validate_main([str(GOOD / "*.yaml")], doubles.TREEFILE_BEHAVIOURS, registry, out=out, err=err)
    assert code == 0, err.getvalue()
    assert err.getvalue() == ""
    assert len(out.getvalue().splitlines()) == len(list(GOOD.glob("*.yaml")))


def test_validate_main_reports_a_glob_that_matches_nothing(registry):
    err = io.StringIO()
    code = validate_main(
        [str(BAD / "nothing_*.yaml")], doubles.TREEFILE_BEHAVIOURS, registry, out=io.StringIO(), err=err
    )
    assert code == 2
    assert "no file matches" in err.getvalue()


def test_a_behaviour_name_used_as_node_type_hints_at_the_behaviour_form(tmp_path, registry):
    path = tmp_path / "t.yaml"
    path.write_text("afi_tree: 1\ntree:\n  Checked: {radius_m: 0.1}\n")
    with pytest.raises(TreeFileError) as info:
        load_tree(path, doubles.TREEFILE_BEHAVIOURS, registry)
    (error,) = info.value.errors
    assert (error.line, error.column, error.key) == (3, 3, "Checked")
    assert "write `behaviour: Checked`" in error.message
