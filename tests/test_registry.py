"""The plugin registry: discovery through the entry-point group, duplicates, parameters, and the outsider's path."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
import types
from dataclasses import dataclass
from pathlib import Path

import pytest

from afi_bt import PluginSpec, hookimpl
from afi_bt.params import ParameterError
from afi_bt.registry import KIND_HOOKS, PluginRegistry, RegistryError, UnknownPluginError
from afi_bt.testing import doubles


def test_builtins_come_through_the_entry_point_group():
    registry = PluginRegistry()
    packages = {p.package for p in registry.all()}
    assert all(pkg.startswith("afi-bt:") for pkg in packages), packages
    assert "rule_based" in registry.names("decomposer")
    assert "piper" in registry.names("kinematics")
    assert set(registry.as_json()) == set(KIND_HOOKS) == {
        "vla", "subfield", "perception", "decomposer", "robot", "kinematics"
    }  # fmt: skip


def _module(name: str, **hooks: object) -> types.ModuleType:
    module = types.ModuleType(name)
    for hook, fn in hooks.items():
        setattr(module, hook, hookimpl(fn))  # type: ignore[arg-type]
    return module


def test_two_plugins_with_one_name_is_an_error_naming_both_packages():
    a = _module("pkg_a", afi_vla_backbones=lambda: [PluginSpec("same", object)])
    b = _module("pkg_b", afi_vla_backbones=lambda: [PluginSpec("same", object)])
    with pytest.raises(RegistryError, match=r"'same'.*pkg-a.*pkg-b"):
        PluginRegistry(load_entry_points=False, extra_modules=[("pkg-a", a), ("pkg-b", b)])


def test_unknown_plugin_lists_the_known_ones_closest_first():
    registry = PluginRegistry(load_entry_points=False, extra_modules=[("doubles", doubles)])
    with pytest.raises(UnknownPluginError) as info:
        registry.get("vla", "double_vl")
    assert info.value.choices[0] == "double_vla"
    assert "known: double_vla" in str(info.value)


@dataclass
class GainConfig:
    """Parameters.

    Attributes:
        gain: how much, unitless.
        radius_m: how far.
    """

    gain: float = 1.0
    radius_m: float = 0.1

    def __post_init__(self) -> None:
        if self.radius_m <= 0:
            raise ValueError(f"radius_m must be positive, got {self.radius_m}")


def test_parameters_are_listed_coerced_and_validated():
    module = _module(
        "gains", afi_affordance_subfields=lambda: [PluginSpec("gain", lambda c: c, GainConfig, "x")]
    )
    registry = PluginRegistry(load_entry_points=False, extra_modules=[("gains", module)])
    params = registry.as_json()["subfield"][0]["params"]
    assert params == [
        {"name": "gain", "type": "float", "default": 1.0, "doc": "how much, unitless."},
        {"name": "radius_m", "type": "float", "default": 0.1, "doc": "how far."},
    ]
    assert registry.create("subfield", "gain", {"gain": "2", "radius_m": 1}) == GainConfig(2.0, 1.0)
    with pytest.raises(ParameterError) as info:
        registry.build_config("subfield", "gain", {"radius": 0.2})
    assert info.value.key == "radius" and info.value.choices[0] == "radius_m"
    with pytest.raises(ParameterError, match="radius_m must be positive") as info:
        registry.build_config("subfield", "gain", {"radius_m": -1})
    assert info.value.key == "radius_m"


# -- the outsider's path: a package written to a temporary directory, found through its entry-point metadata ----

OUTSIDER = '''
"""A third-party plugin package: a VLA that waves joint 1 and a robot that obeys perfectly."""
from dataclasses import dataclass
import numpy as np
from afi_bt import PluginSpec, hookimpl
from afi_bt.testing.doubles import DoubleRobot, DoubleRobotConfig


@dataclass
class WaveConfig:
    """Wave parameters.

    Attributes:
        amplitude_rad: how far joint 1 swings.
    """
    amplitude_rad: float = 0.1


class WaveVLA:
    chunk_length = 4

    def __init__(self, config):
        self.amplitude = config.amplitude_rad

    def reset(self):
        pass

    def sample_chunks(self, observation, num_samples, noise_std, rng):
        base = np.append(observation.joint_positions_rad, observation.gripper_opening_m)
        chunk = np.repeat(base[None], self.chunk_length, axis=0)
        chunk[:, 0] += self.amplitude
        return np.repeat(chunk[None], num_samples, axis=0)


@hookimpl
def afi_vla_backbones():
    return [PluginSpec("wave", WaveVLA, WaveConfig, "Waves joint 1.")]


@hookimpl
def afi_robot_drivers():
    return [PluginSpec("perfect_arm", DoubleRobot, DoubleRobotConfig, "Obeys perfectly.")]
'''

TREE = """\
afi_tree: 1
name: outsider
plugins:
  arm: {kind: robot, type: perfect_arm, params: {succeed_after_steps: 4}}
  waver: {kind: vla, type: wave, params: {amplitude_rad: 0.05}}
episode: {robot: arm, max_steps: 20}
tree:
  behaviour: ExecuteVLA
  params: {vla: waver}
"""


@pytest.fixture
def outsider_package(tmp_path: Path) -> Path:
    site = tmp_path / "site"
    (site / "wave_plugins").mkdir(parents=True)
    (site / "wave_plugins" / "__init__.py").write_text(textwrap.dedent(OUTSIDER))
    info = site / "wave_plugins-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: wave-plugins\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text("[afi_bt]\nwave = wave_plugins\n")
    (tmp_path / "outsider.yaml").write_text(TREE)
    return tmp_path


def _afi(args: list[str], site: Path, cwd: Path) -> subprocess.CompletedProcess[str]:
    env = dict(os.environ, PYTHONPATH=str(site) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    return subprocess.run(
        [sys.executable, "-m", "afi_bt.cli", *args],
        capture_output=True,
        text=True,
        env=env,
        cwd=cwd,
        timeout=120,
    )


def test_a_third_party_package_is_listed_and_its_plugins_drive_a_tree(outsider_package: Path):
    site = outsider_package / "site"
    listing = _afi(["plugins", "--json"], site, outsider_package)
    assert listing.returncode == 0, listing.stderr
    plugins = json.loads(listing.stdout)
    wave = next(p for p in plugins["vla"] if p["name"] == "wave")
    assert wave["package"] == "wave-plugins:wave"
    assert wave["params"][0]["name"] == "amplitude_rad"
    assert any(p["name"] == "perfect_arm" for p in plugins["robot"])

    run = _afi(["run", "outsider.yaml", "--json", "--quiet", "--out", "runs"], site, outsider_package)
    assert run.returncode == 0, run.stderr
    result = json.loads(run.stdout.strip().splitlines()[-1])
    assert result["success"] is True and result["steps"] == 6
    ticks = Path(result["run_dir"], "ticks.jsonl").read_text().splitlines()
    assert json.loads(ticks[0])["nodes"]["ExecuteVLA"][0] == "RUNNING"
