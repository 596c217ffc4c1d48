"""What a loaded tree file is: plugin instances, episode settings and the node tree, with source positions."""

from __future__ import annotations

import dataclasses
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

from afi_bt.treefile.errors import SourcePos

#: The tree-file format versions this loader reads (`afi_tree:` at the top of every file).
SUPPORTED_VERSIONS = (1,)


# -- options of composites and decorators (validated like behaviour parameters) --------------------------------


@dataclass
class MemoryOptions:
    """Options of `sequence` and `selector`.

    Attributes:
        memory: resume at the child that was RUNNING on the previous tick instead of starting over from the first.
    """

    memory: bool = False


@dataclass
class ParallelOptions:
    """Options of `parallel` (all children are ticked every tick).

    Attributes:
        policy: success_on_all (every child succeeded), success_on_one (one succeeded, the rest run) or
            success_on_selected (the children named in `selected` succeeded). Any child's FAILURE fails it.
        synchronise: with success_on_all / success_on_selected, stop ticking children that already succeeded
            until the policy is met.
        selected: with success_on_selected, the `name:`s of the children that must succeed.
    """

    policy: Literal["success_on_all", "success_on_one", "success_on_selected"] = "success_on_all"
    synchronise: bool = False
    selected: list[str] = field(default_factory=list)

    def __post_init__(self) -> None:
        if self.policy == "success_on_selected" and not self.selected:
            raise ValueError(
                "selected must list the names of the children that must succeed (policy success_on_selected)"
            )
        if self.selected and self.policy != "success_on_selected":
            raise ValueError(f"selected is only used with policy success_on_selected, not {self.policy}")
        if self.synchronise and self.policy == "success_on_one":
            raise ValueError("synchronise has no meaning with policy success_on_one; remove it")


@dataclass
class RetryOptions:
    """Options of `retry`: re-run the child after a failure.

    Attributes:
        num_failures: failures allowed before the decorator itself fails.
    """

    num_failures: int

    def __post_init__(self) -> None:
        if self.num_failures < 1:
            raise ValueError(f"num_failures must be at least 1, got {self.num_failures}")


@dataclass
class RepeatOptions:
    """Options of `repeat`: re-run the child after each success.

    Attributes:
        num_success: successes needed before the decorator succeeds (-1: repeat forever).
    """

    num_success: int

    def __post_init__(self) -> None:
        if self.num_success < 1 and self.num_success != -1:
            raise ValueError(f"num_success must be at least 1 (or -1 for forever), got {self.num_success}")


@dataclass
class TimeoutOptions:
    """Options of `timeout`: fail the child if it is still RUNNING after a duration.

    Attributes:
        duration_s: how long the child may run.
        clock: tree (counted in control ticks, so a simulation faster than real time times out at the same step)
            or wall (py_trees' Timeout, the wall clock).
    """

    duration_s: float
    clock: Literal["tree", "wall"] = "tree"

    def __post_init__(self) -> None:
        if not self.duration_s > 0:
            raise ValueError(f"duration_s must be positive, got {self.duration_s}")


@dataclass
class OneShotOptions:
    """Options of `oneshot`: run the child to completion once, then keep returning that result.

    Attributes:
        policy: on_completion (SUCCESS or FAILURE ends it) or on_successful_completion (failures are re-run).
    """

    policy: Literal["on_completion", "on_successful_completion"] = "on_completion"


@dataclass
class RateLimitOptions:
    """Options of `rate_limit`: tick the child at most at a rate, returning its last status in between.

    Attributes:
        period_ticks: tick the child every this many ticks (give this or rate_hz).
        rate_hz: tick the child at most this often; converted to whole ticks (rounded up) at the tree's control
            period.
    """

    period_ticks: int | None = None
    rate_hz: float | None = None

    def __post_init__(self) -> None:
        if (self.period_ticks is None) == (self.rate_hz is None):
            raise ValueError("period_ticks or rate_hz: give exactly one of them")
        if self.period_ticks is not None and self.period_ticks < 1:
            raise ValueError(f"period_ticks must be at least 1, got {self.period_ticks}")
        if self.rate_hz is not None and not self.rate_hz > 0:
            raise ValueError(f"rate_hz must be positive, got {self.rate_hz}")


@dataclass(frozen=True)
class NodeKind:
    """A composite or decorator keyword of the tree format.

    Attributes:
        name: the YAML keyword (`sequence`, `retry`, ...).
        category: composite (has `children:`) or decorator (has one `child:`).
        options: the dataclass its other keys are validated against, or None (only `name:` and the child).
        description: one line for the format documentation.
    """

    name: str
    category: Literal["composite", "decorator"]
    options: type | None
    description: str


NODE_KINDS: dict[str, NodeKind] = {
    kind.name: kind
    for kind in [
        NodeKind("sequence", "composite", MemoryOptions, "tick children in order while they succeed"),
        NodeKind("selector", "composite", MemoryOptions, "tick children in order until one does not fail"),
        NodeKind("parallel", "composite", ParallelOptions, "tick all children every tick"),
        NodeKind("inverter", "decorator", None, "swap SUCCESS and FAILURE"),
        NodeKind("retry", "decorator", RetryOptions, "re-run the child after failures"),
        NodeKind("repeat", "decorator", RepeatOptions, "re-run the child after successes"),
        NodeKind("timeout", "decorator", TimeoutOptions, "fail the child if it runs too long"),
        NodeKind("oneshot", "decorator", OneShotOptions, "run the child to completion once"),
        NodeKind("rate_limit", "decorator", RateLimitOptions, "tick the child at most at a rate"),
        NodeKind("success_is_running", "decorator", None, "SUCCESS -> RUNNING"),
        NodeKind("success_is_failure", "decorator", None, "SUCCESS -> FAILURE"),
        NodeKind("failure_is_success", "decorator", None, "FAILURE -> SUCCESS"),
        NodeKind("failure_is_running", "decorator", None, "FAILURE -> RUNNING"),
        NodeKind("running_is_failure", "decorator", None, "RUNNING -> FAILURE"),
        NodeKind("running_is_success", "decorator", None, "RUNNING -> SUCCESS"),
    ]
}


# -- the episode section ------------------------------------------------------------------------------------------


@dataclass
class EpisodeSettings:
    """The `episode:` section: runner settings a tree carries (every key optional; the runner has defaults).

    Attributes:
        robot: the robot plugin instance (an id under `plugins:`) the episode runs on.
        max_steps: control ticks before the episode is cut off.
        seed: the episode seed (rng of sampling, scene randomisation) when the command line gives none.
        task: the default task name (place_carrot, remove_lid, slot_pen, stack_tape for the simulated Piper).
        condition: the default condition (id, position, color, task, background).
        instruction: the language instruction, when it should differ from the task's own.
        control_period_s: seconds per tick when the robot does not state its control rate.
    """

    robot: str | None = field(default=None, metadata={"plugin_kind": "robot"})
    max_steps: int | None = None
    seed: int | None = None
    task: str | None = None
    condition: str | None = None
    instruction: str | None = None
    control_period_s: float | None = None

    def __post_init__(self) -> None:
        if self.max_steps is not None and self.max_steps < 1:
            raise ValueError(f"max_steps must be at least 1, got {self.max_steps}")
        if self.control_period_s is not None and not self.control_period_s > 0:
            raise ValueError(f"control_period_s must be positive, got {self.control_period_s}")


# -- the definition --------------------------------------------------------------------------------------------


@dataclass
class PluginDef:
    """One entry of `plugins:`: an instance id bound to a registered plugin with its parameters.

    Attributes:
        id: the instance id behaviours refer to (the key under `plugins:`).
        kind: the plugin kind (vla, subfield, perception, decomposer, robot, kinematics).
        type: the registered plugin name within the kind.
        params: the parameters as written (plain values; `--set` overrides edit these).
        config: the validated parameter dataclass (None for a plugin without parameters).
        pos: where the entry is written.
    """

    id: str
    kind: str
    type: str
    params: dict[str, Any]
    config: Any
    pos: SourcePos

    def same_definition(self, other: PluginDef) -> bool:
        return (self.kind, self.type, self.params) == (other.kind, other.type, other.params)


@dataclass
class NodeDef:
    """One node of the tree.

    Attributes:
        kind: `behaviour`, or a composite/decorator keyword from NODE_KINDS.
        name: the node's name (given by `name:`, else the behaviour class or the keyword in title case).
        pos: where the node is written (for a subtree's root: in the included file).
        behaviour: for a behaviour node, its class name.
        cls: for a behaviour node, its class.
        params: for a behaviour, its parameters as written; for a composite/decorator, its options as written.
        config: the validated Params / options dataclass (None where there is none).
        remap: for a behaviour, port -> blackboard key.
        children: the child nodes (one for a decorator, none for a behaviour).
        subtree: where this node was inlined from (`subtree: alias`), else None.
        explicit_name: whether `name:` was given.
    """

    kind: str
    name: str
    pos: SourcePos
    behaviour: str | None = None
    cls: type | None = None
    params: dict[str, Any] = field(default_factory=dict)
    config: Any = None
    remap: dict[str, str] = field(default_factory=dict)
    children: list[NodeDef] = field(default_factory=list)
    subtree: str | None = None
    explicit_name: bool = False

    def walk(self) -> Iterator[NodeDef]:
        """This node and all below it, depth first, in file order."""
        yield self
        for child in self.children:
            yield from child.walk()

    def to_data(self) -> dict[str, Any]:
        """The node as tree-file data (subtrees inlined), e.g. to record the tree a run really used."""
        if self.kind == "behaviour":
            out: dict[str, Any] = {"behaviour": self.behaviour, "name": self.name}
            if self.params:
                out["params"] = _plain(self.params)
            if self.remap:
                out["remap"] = dict(self.remap)
            return out
        body: dict[str, Any] = {"name": self.name, **_plain(self.params)}
        if NODE_KINDS[self.kind].category == "composite":
            body["children"] = [child.to_data() for child in self.children]
        else:
            body["child"] = self.children[0].to_data()
        return {self.kind: body}


@dataclass
class TreeDefinition:
    """A validated tree file with everything it included.

    Attributes:
        name: the tree's name (`name:`, default the file stem).
        description: one line (`description:`).
        path: the file it was loaded from.
        version: the format version (`afi_tree:`).
        plugins: instance id -> plugin definition (the file's own and every included file's).
        episode: the episode settings as given (only the keys the file sets), coerced to their types.
        root: the root node.
        includes: alias -> resolved path of every file this one includes (directly).
        files: every file read (this one first), for watchers and error messages.
        behaviours: the behaviour table it was validated against (name -> class).
        registry: the plugin registry it was validated against.
    """

    name: str
    description: str
    path: Path
    version: int
    plugins: dict[str, PluginDef]
    episode: dict[str, Any]
    root: NodeDef
    includes: dict[str, Path] = field(default_factory=dict)
    files: list[Path] = field(default_factory=list)
    behaviours: dict[str, type] = field(default_factory=dict, repr=False, compare=False)
    registry: Any = field(default=None, repr=False, compare=False)

    def nodes(self) -> list[NodeDef]:
        """Every node, depth first, in file order."""
        return list(self.root.walk())

    def find_nodes(self, name: str) -> list[NodeDef]:
        """The nodes named `name`."""
        return [node for node in self.root.walk() if node.name == name]

    def replace(self, **changes: Any) -> TreeDefinition:
        return dataclasses.replace(self, **changes)

    def to_data(self) -> dict[str, Any]:
        """A self-contained tree file's data (includes inlined, overrides applied): `yaml.safe_dump` it."""
        out: dict[str, Any] = {"afi_tree": self.version, "name": self.name}
        if self.description:
            out["description"] = self.description
        out["plugins"] = {
            pid: {"kind": p.kind, "type": p.type, **({"params": _plain(p.params)} if p.params else {})}
            for pid, p in self.plugins.items()
        }
        if self.episode:
            out["episode"] = _plain(self.episode)
        out["tree"] = self.root.to_data()
        return out


def _plain(value: Any) -> Any:
    """Plain dicts, lists and scalars (no position-carrying subclasses, no tuples) for YAML and JSON."""
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    return value
