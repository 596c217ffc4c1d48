"""Registers afi-bt's built-in plugins through the `afi_bt` entry-point group, exactly as a third party would.

Each hook imports its modules lazily, so that listing plugins does not import torch or open3d.
"""

from __future__ import annotations

from afi_bt import PluginSpec, hookimpl
