"""afi-bt: Affordance Field Intervention as a py_trees behaviour tree around a VLA policy."""

from afi_bt.hookspecs import hookimpl
from afi_bt.registry import PluginRegistry, PluginSpec, default_registry

__all__ = ["PluginRegistry", "PluginSpec", "default_registry", "hookimpl"]
__version__ = "0.1.0"
