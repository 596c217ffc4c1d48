"""The base class of afi-bt behaviours: parameters, declared blackboard ports with remapping, shared context."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, ClassVar

import py_trees
from py_trees.common import Access

from afi_bt.context import AgentContext

#: Where the shared keys live on the py_trees blackboard; a port `eef_position_m` defaults to `/afi/eef_position_m`.
NAMESPACE = "/afi/"


class AFIBehaviour(py_trees.behaviour.Behaviour):
    """A py_trees behaviour whose blackboard keys are declared as ports and can be rewired by a tree file.

    Subclasses declare:
        Params: the parameter dataclass (defaults, units in names, validation in `__post_init__`) or None.
        READS: port name -> what it carries (read access).
        WRITES: port name -> what it carries (write access).
    A port `p` lives at `/afi/p` unless the tree's `remap:` sends it elsewhere (`remap: {p: /afi/other}`).
    Inside the behaviour, `self.bb.p` reads or writes the port wherever it is mapped.

    Args:
        name: the behaviour's name in the tree (shown by the debugger and the tick log).
        params: an instance of `Params` (None: the defaults).
        context: the tree's shared plugins, rng and clock.
        remap: port name -> blackboard key.
    """

    Params: ClassVar[type | None] = None
    READS: ClassVar[dict[str, str]] = {}
    WRITES: ClassVar[dict[str, str]] = {}
    #: Ports stored under another key than their own name when the tree does not remap them.
    DEFAULT_KEYS: ClassVar[dict[str, str]] = {}

    def __init__(
        self,
        name: str,
        params: Any = None,
        context: AgentContext | None = None,
        remap: Mapping[str, str] | None = None,
    ) -> None:
        super().__init__(name=name)
        if params is None and self.Params is not None:
            params = self.Params()
        self.params = params
        self.context = context if context is not None else AgentContext()
        remap = dict(remap or {})
        unknown = set(remap) - set(self.READS) - set(self.WRITES)
        if unknown:
            ports = sorted(set(self.READS) | set(self.WRITES))
            raise ValueError(
                f"{type(self).__name__} has no port(s) {sorted(unknown)}; ports: {', '.join(ports)}"
            )
        self.bb = self.attach_blackboard_client(name=name)
        for port in self.READS:
            self.bb.register_key(key=port, access=Access.READ, remap_to=self.port_key(port, remap))
        for port in self.WRITES:
            self.bb.register_key(key=port, access=Access.WRITE, remap_to=self.port_key(port, remap))

    @classmethod
    def port_key(cls, port: str, remap: Mapping[str, str]) -> str:
        """The absolute blackboard key of `port` under `remap`."""
        key = remap.get(port, cls.DEFAULT_KEYS.get(port, port))
        return key if key.startswith("/") else NAMESPACE + key

    def reset_episode(self) -> None:
        """Forget what the behaviour learnt during the last episode (the runner calls it before each one)."""

    def read(self, port: str, default: Any = None) -> Any:
        """The value on `port`, or `default` when nothing was written there yet."""
        try:
            return getattr(self.bb, port)
        except KeyError:
            return default

    def say(self, message: str) -> None:
        """Set the feedback message a human watching the tick reads."""
        self.feedback_message = message
