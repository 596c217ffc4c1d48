"""The whole plugin API of afi-bt: one hook per plugin kind.

A plugin package is an ordinary Python module that implements some of these hooks, marked with
`afi_bt.hookimpl`, and announces itself in its packaging metadata through the entry-point group `afi_bt`::

    # pyproject.toml of the plugin package
    [project.entry-points.afi_bt]
    my_plugins = "my_package.afi_plugins"

    # my_package/afi_plugins.py
    from afi_bt import PluginSpec, hookimpl

    @hookimpl
    def afi_vla_backbones():
        return [PluginSpec("my_vla", MyVLA, MyVLAConfig, "My policy, served locally.")]

Every hook takes no arguments and returns a list of `PluginSpec`. A spec names the plugin (the name YAML trees
use), the factory that builds it from its parameters (`factory(config)`), the parameter dataclass (defaults,
units in field names, validation in `__post_init__`) and one line of description. The built-in plugins of
afi-bt are registered through this same group (`afi_bt.plugins.builtin`, `afi_bt.robots.sim_piper.plugin`).

Two plugins of one kind with the same name are an error that names both packages. Hook names share the prefix
`afi_`, so `grep -r "def afi_"` finds every implementation.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import pluggy

if TYPE_CHECKING:
    from afi_bt.registry import PluginSpec

PROJECT_NAME = "afi_bt"
#: The entry-point group every plugin package (built-in or third-party) is found through.
ENTRY_POINT_GROUP = "afi_bt"

hookspec = pluggy.HookspecMarker(PROJECT_NAME)
hookimpl = pluggy.HookimplMarker(PROJECT_NAME)


@hookspec
def afi_vla_backbones() -> list[PluginSpec]:
    """Register vision-language-action policies (`afi_bt.interfaces.VLABackbone`).

    Called once when the registry loads. Return one spec per backbone; the factory receives the parameter
    dataclass (checkpoint path, device, ...) and returns an object with `chunk_length`, `reset()` and
    `sample_chunks(observation, num_samples, noise_std, rng) -> (K, H, 7)`.
    """
    raise NotImplementedError


@hookspec
def afi_affordance_subfields() -> list[PluginSpec]:
    """Register affordance subfields (`afi_bt.interfaces.AffordanceSubfield`).

    Called once when the registry loads. The factory's object computes an (N, N, N) cost in [0, 1] on the
    voxel grid from the scene geometry; the SAF fuses any number of them with weights given in the tree.
    """
    raise NotImplementedError


@hookspec
def afi_perception_models() -> list[PluginSpec]:
    """Register perception models (`afi_bt.interfaces.PerceptionModel`): phrase + camera frame -> mask.

    Called once when the registry loads.
    """
    raise NotImplementedError


@hookspec
def afi_task_decomposers() -> list[PluginSpec]:
    """Register task decomposers (`afi_bt.interfaces.TaskDecomposer`): instruction -> ordered stages.

    Called once when the registry loads.
    """
    raise NotImplementedError


@hookspec
def afi_robot_drivers() -> list[PluginSpec]:
    """Register robot drivers (`afi_bt.interfaces.RobotDriver`), simulated or real.

    Called once when the registry loads. The engine wraps every driver in its safety filter; a driver never
    needs to (and cannot) bypass it.
    """
    raise NotImplementedError


@hookspec
def afi_kinematics_models() -> list[PluginSpec]:
    """Register kinematics models (`afi_bt.interfaces.KinematicsModel`), one per robot.

    Called once when the registry loads. Used to turn VLA joint chunks into EEF trajectories for scoring and
    waypoints into joint targets.
    """
    raise NotImplementedError
