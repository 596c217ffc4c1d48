"""The plugin registry: finds plugin packages through the `afi_bt` entry-point group and builds plugins by name."""

from __future__ import annotations

import dataclasses
import importlib.metadata
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from types import ModuleType
from typing import Any

import pluggy

from afi_bt import hookspecs
from afi_bt.params import ParameterError, ParamInfo, build_params, closest_first, describe_params

#: Plugin kind -> the hook that registers it. The kind names are what YAML trees and `afi plugins` use.
KIND_HOOKS: dict[str, str] = {
    "vla": "afi_vla_backbones",
    "subfield": "afi_affordance_subfields",
    "perception": "afi_perception_models",
    "decomposer": "afi_task_decomposers",
    "robot": "afi_robot_drivers",
    "kinematics": "afi_kinematics_models",
}


@dataclass(frozen=True)
class PluginSpec:
    """How to build one plugin.

    Attributes:
        name: the registered name YAML trees use (unique within its kind).
        factory: called as `factory(config)` with an instance of `config_cls`; returns the plugin.
        config_cls: parameter dataclass (defaults, units in names, validation in `__post_init__`), or None.
        description: one line for `afi plugins`.
    """

    name: str
    factory: Callable[[Any], Any]
    config_cls: type | None = None
    description: str = ""


@dataclass(frozen=True)
class RegisteredPlugin:
    """A spec together with where it came from."""

    kind: str
    spec: PluginSpec
    package: str

    def params(self) -> list[ParamInfo]:
        return describe_params(self.spec.config_cls)


class RegistryError(Exception):
    """The set of installed plugins is inconsistent (for example two plugins share a name)."""


class UnknownPluginError(ParameterError):
    """A tree asked for a plugin name that nobody registered."""


class PluginRegistry:
    """All plugins of all kinds, found through entry points (or added by hand in tests).

    Args:
        load_entry_points: discover installed plugin packages through the `afi_bt` group.
        extra_modules: more hook-implementing modules or objects, as (package name, module) pairs.
    """

    def __init__(
        self, load_entry_points: bool = True, extra_modules: Iterable[tuple[str, ModuleType | object]] = ()
    ) -> None:
        self._pm = pluggy.PluginManager(hookspecs.PROJECT_NAME)
        self._pm.add_hookspecs(hookspecs)
        self._package_of: dict[int, str] = {}
        self._plugins: dict[str, dict[str, RegisteredPlugin]] = {kind: {} for kind in KIND_HOOKS}
        if load_entry_points:
            for entry_point in importlib.metadata.entry_points(group=hookspecs.ENTRY_POINT_GROUP):
                module = entry_point.load()
                package = entry_point.dist.name if entry_point.dist else entry_point.module
                self._register_module(module, f"{package}:{entry_point.name}")
        for package, module in extra_modules:
            self._register_module(module, package)
        self._collect()

    def _register_module(self, module: ModuleType | object, package: str) -> None:
        if self._pm.is_registered(module):
            return
        self._pm.register(module, name=package)
        self._package_of[id(module)] = package

    def _collect(self) -> None:
        for kind, hook_name in KIND_HOOKS.items():
            hook = getattr(self._pm.hook, hook_name)
            for impl in hook.get_hookimpls():
                package = self._package_of.get(id(impl.plugin), impl.plugin_name)
                for spec in impl.function() or []:
                    if not isinstance(spec, PluginSpec):
                        raise RegistryError(
                            f"{package}: {hook_name} returned {spec!r}, expected PluginSpec items"
                        )
                    existing = self._plugins[kind].get(spec.name)
                    if existing is not None:
                        raise RegistryError(
                            f"two {kind} plugins are named '{spec.name}': one from {existing.package}, "
                            f"one from {package}; uninstall one or rename it"
                        )
                    self._plugins[kind][spec.name] = RegisteredPlugin(kind, spec, package)

    # -- queries ---------------------------------------------------------------------------------------------

    def kinds(self) -> list[str]:
        return list(KIND_HOOKS)

    def names(self, kind: str) -> list[str]:
        self._check_kind(kind)
        return sorted(self._plugins[kind])

    def get(self, kind: str, name: str) -> RegisteredPlugin:
        """The registered plugin `name` of `kind`, or UnknownPluginError listing the known ones."""
        self._check_kind(kind)
        try:
            return self._plugins[kind][name]
        except KeyError:
            choices = closest_first(name, self._plugins[kind])
            raise UnknownPluginError(
                f"unknown {kind} plugin '{name}'; known: {', '.join(choices) or '(none installed)'}",
                key=name,
                choices=choices,
            ) from None

    def all(self) -> list[RegisteredPlugin]:
        return [p for kind in KIND_HOOKS for _, p in sorted(self._plugins[kind].items())]

    def build_config(self, kind: str, name: str, params: Mapping[str, Any] | None = None) -> Any:
        """Validate `params` against the plugin's parameter dataclass; raises ParameterError."""
        plugin = self.get(kind, name)
        if plugin.spec.config_cls is None:
            if params:
                first = next(iter(params))
                raise ParameterError(f"{kind} plugin '{name}' takes no parameters, got '{first}'", key=first)
            return None
        return build_params(plugin.spec.config_cls, params)

    def create(self, kind: str, name: str, params: Mapping[str, Any] | None = None) -> Any:
        """Build the plugin `name` of `kind` with `params` (validated first)."""
        config = self.build_config(kind, name, params)
        plugin = self.get(kind, name)
        return plugin.spec.factory(config) if config is not None else plugin.spec.factory(None)

    def as_json(self) -> dict[str, list[dict[str, Any]]]:
        """Every kind with every plugin, its package and parameters (what `afi plugins --json` prints)."""
        return {
            kind: [
                {
                    "name": p.spec.name,
                    "package": p.package,
                    "description": p.spec.description,
                    "params": [dataclasses.asdict(info) for info in p.params()],
                }
                for _, p in sorted(self._plugins[kind].items())
            ]
            for kind in KIND_HOOKS
        }

    def _check_kind(self, kind: str) -> None:
        if kind not in KIND_HOOKS:
            choices = closest_first(kind, KIND_HOOKS)
            raise ParameterError(
                f"unknown plugin kind '{kind}'; kinds: {', '.join(choices)}", key=kind, choices=choices
            )


_default: PluginRegistry | None = None


def default_registry() -> PluginRegistry:
    """The process-wide registry of installed plugins (loaded on first use)."""
    global _default
    if _default is None:
        _default = PluginRegistry()
    return _default
