"""Build a loaded TreeDefinition: create its plugin instances and the py_trees nodes, wired to one context."""

from __future__ import annotations

import uuid
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import py_trees
from py_trees import common, composites, decorators
from py_trees.behaviour import Behaviour

from afi_bt.context import AgentContext
from afi_bt.treefile.decorators import RateLimit, TickTimeout, ticks_for
from afi_bt.treefile.definition import NODE_KINDS, NodeDef, TreeDefinition
from afi_bt.treefile.errors import TreeError, TreeFileError

#: Control period when neither the robot (`control_rate_hz`) nor `episode.control_period_s` gives one.
DEFAULT_CONTROL_PERIOD_S = 0.1

_STATUS_DECORATORS: dict[str, type[decorators.Decorator]] = {
    "inverter": decorators.Inverter,
    "success_is_running": decorators.SuccessIsRunning,
    "success_is_failure": decorators.SuccessIsFailure,
    "failure_is_success": decorators.FailureIsSuccess,
    "failure_is_running": decorators.FailureIsRunning,
    "running_is_failure": decorators.RunningIsFailure,
    "running_is_success": decorators.RunningIsSuccess,
}


@dataclass
class BuiltTree:
    """A tree ready to tick.

    Attributes:
        root: the root py_trees node (wrap it in `py_trees.trees.BehaviourTree` or tick it directly).
        context: the plugins, rng and clock its behaviours share.
        definition: what it was built from.
        sources: py_trees node id -> the NodeDef it was built from (source file and line for the debugger).
    """

    root: Behaviour
    context: AgentContext
    definition: TreeDefinition
    sources: dict[uuid.UUID, NodeDef] = field(default_factory=dict)


def control_period_of(definition: TreeDefinition, plugins: dict[str, Any]) -> float:
    """Seconds per tick: the episode robot's `control_rate_hz`, else `episode.control_period_s`, else 0.1."""
    robot = plugins.get(definition.episode.get("robot") or "")
    rate_hz = getattr(robot, "control_rate_hz", None)
    if isinstance(rate_hz, int | float) and rate_hz > 0:
        return 1.0 / float(rate_hz)
    period_s = definition.episode.get("control_period_s")
    return float(period_s) if period_s else DEFAULT_CONTROL_PERIOD_S


def create_plugins(definition: TreeDefinition, registry: Any = None) -> tuple[dict[str, Any], dict[str, str]]:
    """Create every plugin instance of `definition` (instance id -> object, instance id -> kind).

    Raises:
        TreeFileError: a factory refused its (valid-looking) parameters or a file it needs is missing; the
            error points at the plugin's entry in the tree file.
    """
    registry = registry if registry is not None else definition.registry
    if registry is None:
        from afi_bt.registry import default_registry

        registry = default_registry()
    plugins: dict[str, Any] = {}
    kinds: dict[str, str] = {}
    for pid, plugin in definition.plugins.items():
        try:
            plugins[pid] = registry.create(plugin.kind, plugin.type, plugin.params)
        except (ValueError, OSError) as exc:
            # Bad input (a checkpoint path, a port); other exceptions are bugs and propagate.
            raise TreeFileError(
                [
                    TreeError.at(
                        plugin.pos,
                        pid,
                        f"could not create {plugin.kind} plugin '{plugin.type}' ({pid}): {exc}",
                    )
                ]
            ) from exc
        kinds[pid] = plugin.kind
    return plugins, kinds


def build_tree(
    definition: TreeDefinition,
    registry: Any = None,
    behaviours: dict[str, type] | None = None,
    rng: np.random.Generator | None = None,
    context: AgentContext | None = None,
) -> BuiltTree:
    """Instantiate the plugins (through `registry.create`) and the py_trees nodes of `definition`.

    Args:
        definition: a loaded (and possibly overridden) tree.
        registry: the plugin registry (default: the one it was loaded with).
        behaviours: class name -> class, to substitute behaviour classes (default: the classes it was loaded with).
        rng: the episode's generator (default: seeded from `episode.seed`, else 0).
        context: an existing context to build into (its plugins are kept; the tree's are added).
    """
    plugins, kinds = create_plugins(definition, registry)
    if context is None:
        seed = definition.episode.get("seed")
        context = AgentContext(
            rng=rng if rng is not None else np.random.default_rng(seed if seed is not None else 0),
            control_period_s=control_period_of(definition, plugins),
        )
    elif rng is not None:
        context.rng = rng
    context.plugins.update(plugins)
    context.plugin_kinds.update(kinds)
    builder = _NodeBuilder(context, behaviours or {})
    root = builder.build(definition.root)
    return BuiltTree(root=root, context=context, definition=definition, sources=builder.sources)


class _NodeBuilder:
    def __init__(self, context: AgentContext, behaviours: dict[str, type]) -> None:
        self.context = context
        self.behaviours = behaviours
        self.sources: dict[uuid.UUID, NodeDef] = {}

    def build(self, node: NodeDef) -> Behaviour:
        built = self._build(node)
        self.sources[built.id] = node
        return built

    def _build(self, node: NodeDef) -> Behaviour:
        if node.kind == "behaviour":
            cls = self.behaviours.get(node.behaviour or "", node.cls)
            if cls is None:
                raise TreeFileError(
                    [TreeError.at(node.pos, "behaviour", f"behaviour class of '{node.name}' unknown")]
                )
            behaviour: Behaviour = cls(node.name, node.config, self.context, dict(node.remap))
            return behaviour
        children = [self.build(child) for child in node.children]
        options = node.config
        kind = NODE_KINDS[node.kind]
        if kind.name == "sequence":
            return composites.Sequence(node.name, memory=options.memory, children=children)
        if kind.name == "selector":
            return composites.Selector(node.name, memory=options.memory, children=children)
        if kind.name == "parallel":
            return composites.Parallel(
                node.name, policy=_parallel_policy(options, children), children=children
            )
        child = children[0]
        if kind.name in _STATUS_DECORATORS:
            return _STATUS_DECORATORS[kind.name](name=node.name, child=child)
        if kind.name == "retry":
            return decorators.Retry(node.name, child, num_failures=options.num_failures)
        if kind.name == "repeat":
            return decorators.Repeat(node.name, child, num_success=options.num_success)
        if kind.name == "timeout":
            if options.clock == "wall":
                return decorators.Timeout(node.name, child, duration=options.duration_s)
            period_s = self.context.control_period_s
            return TickTimeout(node.name, child, ticks_for(options.duration_s, period_s), period_s)
        if kind.name == "oneshot":
            policy = common.OneShotPolicy[options.policy.upper()]
            return decorators.OneShot(node.name, child, policy=policy)
        if kind.name == "rate_limit":
            period_ticks = options.period_ticks
            if period_ticks is None:
                period_ticks = ticks_for(1.0 / options.rate_hz, self.context.control_period_s)
            return RateLimit(node.name, child, period_ticks=period_ticks)
        raise AssertionError(f"no builder for node kind {kind.name}")  # NODE_KINDS and this function disagree


def _parallel_policy(options: Any, children: list[Behaviour]) -> common.ParallelPolicy.Base:
    if options.policy == "success_on_one":
        return common.ParallelPolicy.SuccessOnOne()
    if options.policy == "success_on_selected":
        by_name = {child.name: child for child in children}
        selected = [by_name[name] for name in options.selected]
        return common.ParallelPolicy.SuccessOnSelected(children=selected, synchronise=options.synchronise)
    return common.ParallelPolicy.SuccessOnAll(synchronise=options.synchronise)


def tree_display(built: BuiltTree) -> str:
    """The built tree as py_trees' ASCII art (for `afi step` and error reports)."""
    return str(py_trees.display.ascii_tree(built.root))
