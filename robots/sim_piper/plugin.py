"""Registers the simulated Piper's plugins (driver, privileged expert) through the `afi_bt` entry-point group."""

from __future__ import annotations

from typing import Any

from afi_bt import PluginSpec, hookimpl


def _make_driver(config: Any) -> Any:
    from afi_bt.robots.sim_piper.sim_piper import SimPiper

    return SimPiper(config)


def _make_expert(config: Any) -> Any:
    from afi_bt.robots.sim_piper.expert import SimExpert

    return SimExpert(config)


@hookimpl
def afi_robot_drivers() -> list[PluginSpec]:
    from afi_bt.robots.sim_piper.config_sim_piper import SimPiperConfig

    return [
        PluginSpec(
            "sim_piper",
            _make_driver,
            SimPiperConfig,
            "Simulated AgileX Piper (MuJoCo): the paper's four tasks x five test conditions, front RGB-D + wrist cameras.",
        )
    ]


@hookimpl
def afi_vla_backbones() -> list[PluginSpec]:
    from afi_bt.robots.sim_piper.expert import ExpertConfig

    return [
        PluginSpec(
            "sim_expert",
            _make_expert,
            ExpertConfig,
            "Privileged scripted expert for the simulated Piper (reads true object poses; demonstrations, upper bound).",
        )
    ]
