"""`--set path=value` overrides: they change what they name, are re-validated, and name the valid choices."""

from __future__ import annotations

from pathlib import Path

import pytest
import tree_doubles as doubles

from afi_bt.treefile import TreeFileError, apply_overrides, build_tree, load_tree

TREE = Path(__file__).parent / "trees" / "good" / "overrides.yaml"


@pytest.fixture(scope="module")
def definition():
    return load_tree(TREE, doubles.TREEFILE_BEHAVIOURS, doubles.treefile_registry())


def node(definition, name):
    (found,) = definition.find_nodes(name)
    return found


def test_overrides_change_plugin_episode_and_node_parameters(definition):
    new = apply_overrides(
        definition,
        [
            "plugins.vla.params.noise_std=1.5",
            "episode.max_steps=100",
            "tree.SAF 2.0 Hz.params.subfields.obstacles=0.5",
            "tree.Retry Probe.num_failures=5",
            "tree.Checked.params.mode=slow",
            "tree.Probe.params.status=failure",
        ],
    )
    assert new.plugins["vla"].config.noise_std == 1.5
    assert new.episode["max_steps"] == 100
    assert node(new, "SAF 2.0 Hz").config.subfields == {"target": 1.0, "obstacles": 0.5}
    assert node(new, "Retry Probe").config.num_failures == 5
    assert node(new, "Checked").config.mode == "slow"
    # The original is untouched.
    assert definition.plugins["vla"].config.noise_std == 1.0
    assert definition.episode["max_steps"] == 250
    assert node(definition, "SAF 2.0 Hz").config.subfields == {"target": 1.0}
    # And the overridden tree builds with the new values.
    built = build_tree(new)
    assert built.context.plugins["vla"].config.noise_std == 1.5
    retry = next(n for n in built.root.iterate() if n.name == "Retry Probe")
    assert retry.num_failures == 5


def test_a_parameter_the_file_left_at_its_default_can_be_set(definition):
    new = apply_overrides(
        definition, ["tree.Checked.params.radius_m=0.25", "tree.Retry Probe.params.num_failures=1"]
    )
    assert node(new, "Checked").config.radius_m == 0.25
    assert node(new, "Retry Probe").config.num_failures == 1


def test_swapping_a_plugin_type_starts_from_its_defaults_and_later_overrides_apply(definition):
    new = apply_overrides(definition, ["plugins.vla.type=broken_vla"])
    assert (new.plugins["vla"].type, new.plugins["vla"].params, new.plugins["vla"].config) == (
        "broken_vla",
        {},
        None,
    )
    new = apply_overrides(
        definition, ["plugins.target.type=fake_obstacles", "plugins.obstacles.type=fake_target"]
    )
    assert new.plugins["obstacles"].config.sigma_m == 0.05
    with pytest.raises(TreeFileError) as info:
        apply_overrides(definition, ["plugins.vla.type=broken_vla", "plugins.vla.params.noise_std=1"])
    assert "takes no parameters" in info.value.errors[0].message


def test_values_are_read_as_yaml(definition):
    new = apply_overrides(
        definition, ["episode.task=stack tape", "episode.seed=3", "plugins.vla.params.chunk_length=8"]
    )
    assert new.episode["task"] == "stack tape" and new.episode["seed"] == 3
    assert new.plugins["vla"].config.chunk_length == 8


@pytest.mark.parametrize(
    ("override", "fragment", "choice"),
    [
        ("plugins.vlaa.params.noise_std=1", "no plugin instance 'vlaa'", "vla"),
        ("plugins.vla.params.noise_sdt=1", "unknown parameter 'noise_sdt'", "noise_std"),
        ("plugins.vla.params.noise_std=-1", "noise_std must be >= 0", None),
        ("plugins.vla.prams.noise_std=1", "set plugins.vla.params", "params"),
        ("plugins.vla.type=fake_vl", "unknown vla plugin 'fake_vl'", "fake_vla"),
        ("episode.max_step=1", "unknown parameter 'max_step'", "max_steps"),
        ("episode.max_steps=0", "max_steps must be at least 1", None),
        ("plugin.vla.params.noise_std=1", "'plugin' is not an override section", "plugins"),
        ("tree.SAF 2.0 Hx.params.vla=vla", "no node named 'SAF 2.0 Hx'", "SAF 2.0 Hz"),
        ("tree.SAF 2.0 Hz.params.vla=target", "a subfield plugin; it needs a vla plugin", "vla"),
        ("tree.SAF 2.0 Hz.params.subfields.obstacle=1", "subfield plugin instance 'obstacle'", "obstacles"),
        ("tree.SAF 2.0 Hz.params.subfeilds.x=1", "no parameter 'subfeilds'", "subfields"),
        ("tree.Checked.params.radius_m=-1", "radius_m must be positive", None),
        ("tree.Checked.params.mode=fsat", "cannot be 'fsat'", "fast"),
        ("tree.Retry Probe.num_failure=1", "has options num_failures", "num_failures"),
        ("tree.Checked.remp.x=1", "set tree.Checked.params", "remap"),
        ("tree.Checked", "must look like path.to.key=value", None),
    ],
)
def test_bad_overrides_name_the_path_and_the_choices(definition, override, fragment, choice):
    with pytest.raises(TreeFileError) as info:
        apply_overrides(definition, [override])
    (error,) = info.value.errors
    assert error.file == "--set"
    assert error.key == override.partition("=")[0] or "=" not in override
    assert fragment in error.message, str(error)
    if choice is not None:
        assert error.choices and error.choices[0] == choice, str(error)


def test_every_bad_override_is_reported_and_a_failed_one_changes_nothing(definition):
    with pytest.raises(TreeFileError) as info:
        apply_overrides(
            definition, ["episode.max_step=1", "tree.Nope.params.x=1", "plugins.vla.params.noise_std=2"]
        )
    assert [e.key for e in info.value.errors] == ["episode.max_step", "tree.Nope.params.x"]
    new = apply_overrides(definition, ["tree.SAF 2.0 Hz.params.vla=vla"])
    assert node(new, "SAF 2.0 Hz").config.vla == "vla"


def test_ambiguous_node_names_are_refused(tmp_path):
    path = tmp_path / "twins.yaml"
    path.write_text(
        "afi_tree: 1\ntree:\n  sequence:\n    children:\n"
        "      - {behaviour: Checked, name: Twin}\n      - {behaviour: Checked, name: Twin}\n"
    )
    definition = load_tree(path, doubles.TREEFILE_BEHAVIOURS, doubles.treefile_registry())
    with pytest.raises(TreeFileError) as info:
        apply_overrides(definition, ["tree.Twin.params.radius_m=1"])
    assert "2 nodes are named 'Twin'" in info.value.errors[0].message
    assert "twins.yaml:5:9" in info.value.errors[0].message
