"""What every behaviour of one tree shares besides the blackboard: its plugin instances, the rng, the clock."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from afi_bt.params import closest_first


def plugin_ref(kind: str, default: str, doc: str = "") -> Any:
    """A behaviour parameter that names a plugin instance of `kind` declared in the tree's `plugins:` section.

    The tree loader checks at load time that the instance exists and is of the right kind. For a list or dict
    parameter, every item (or key) must name such an instance.
    """
    return dataclasses.field(default=default, metadata={"plugin_kind": kind, "doc": doc})


def plugin_refs(kind: str, default_factory: Any, doc: str = "") -> Any:
    """Like `plugin_ref`, for a list of instances or a mapping instance -> weight."""
    return dataclasses.field(default_factory=default_factory, metadata={"plugin_kind": kind, "doc": doc})


@dataclass
class Event:
    """Something worth a line in the tick log: a trap, a rollback, the winner of a scoring round."""

    step: int
    time_s: float
    source: str
    kind: str
    message: str
    data: dict[str, Any] = field(default_factory=dict)


@dataclass
class AgentContext:
    """The non-blackboard state shared by one tree's behaviours.

    Attributes:
        plugins: instance id (the key in the tree's `plugins:` section) -> plugin object.
        plugin_kinds: instance id -> plugin kind ("vla", "subfield", ...).
        rng: the episode's generator (sampling noise, waypoint sampling); seeded from the episode seed.
        control_period_s: seconds between two ticks.
        step: the current tick index within the episode (the runner advances it).
        events: events emitted during the current tick (the runner drains them into the tick log).
    """

    plugins: dict[str, Any] = field(default_factory=dict)
    plugin_kinds: dict[str, str] = field(default_factory=dict)
    rng: np.random.Generator = field(default_factory=lambda: np.random.default_rng(0))
    control_period_s: float = 0.1
    step: int = 0
    events: list[Event] = field(default_factory=list)

    def plugin(self, instance_id: str, kind: str) -> Any:
        """The plugin instance `instance_id`, checked to be of `kind`."""
        if instance_id not in self.plugins:
            known = [i for i, k in self.plugin_kinds.items() if k == kind]
            raise KeyError(
                f"no {kind} plugin instance '{instance_id}' in this tree; declared: "
                f"{', '.join(closest_first(instance_id, known)) or '(none)'}"
            )
        actual = self.plugin_kinds.get(instance_id, kind)
        if actual != kind:
            raise TypeError(f"plugin instance '{instance_id}' is a {actual} plugin, expected a {kind} plugin")
        return self.plugins[instance_id]

    def emit(self, source: str, kind: str, message: str, **data: Any) -> None:
        """Record an event for the tick log (and the live display)."""
        self.events.append(Event(self.step, self.step * self.control_period_s, source, kind, message, data))
