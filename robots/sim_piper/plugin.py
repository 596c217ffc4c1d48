"""Registers the simulated Piper's plugins (driver, privileged expert) through the `afi_bt` entry-point group."""

from __future__ import annotations

from afi_bt import PluginSpec, hookimpl


@hookimpl
def afi_robot_drivers() -> list[PluginSpec]:
    return []
