"""Test doubles: behaviours and plugins that do nothing real, for tests of the tree machinery."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Literal

from py_trees.common import Status

from afi_bt import PluginSpec, hookimpl
from afi_bt.behaviours.base import AFIBehaviour
from afi_bt.context import plugin_ref, plugin_refs
from afi_bt.registry import PluginRegistry

# =====================================================================================================
# Tree-file doubles (tests/test_treefile*.py): behaviours, plugins, and the registry that holds them.
# =====================================================================================================

#: Every fake plugin appends its class name when built (tests check that loading builds none).
CREATED: list[str] = []

_STATUS = {"success": Status.SUCCESS, "failure": Status.FAILURE, "running": Status.RUNNING}


@dataclass
class CountTicksParams:
    """Parameters of CountTicks.

    Attributes:
        status: what every tick returns (success, failure, running).
    """

    status: Literal["success", "failure", "running"] = "success"


class CountTicks(AFIBehaviour):
    """Count its ticks (also on the blackboard, port `ticks`) and return the configured status."""

    Params = CountTicksParams
    WRITES = {"ticks": "how many times this behaviour was ticked"}

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.ticks = 0

    def update(self) -> Status:
        self.ticks += 1
        self.bb.ticks = self.ticks
        self.say(f"tick {self.ticks}: {self.params.status}")
        return _STATUS[self.params.status]


@dataclass
class ReturnStatusParams:
    """Parameters of ReturnStatus.

    Attributes:
        statuses: the statuses of successive ticks (the last one repeats once the list is used up).
        restart: start the list over when the behaviour is entered again (after it finished or was stopped).
    """

    statuses: list[str] = field(default_factory=lambda: ["success"])
    restart: bool = False

    def __post_init__(self) -> None:
        bad = [s for s in self.statuses if s not in _STATUS]
        if bad or not self.statuses:
            raise ValueError(
                f"statuses must be a non-empty list of success, failure, running; got {self.statuses}"
            )


class ReturnStatus(AFIBehaviour):
    """Return the configured statuses tick after tick (and count its ticks)."""

    Params = ReturnStatusParams

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.ticks = 0
        self.index = 0

    def initialise(self) -> None:
        if self.params.restart:
            self.index = 0

    def update(self) -> Status:
        self.ticks += 1
        statuses = self.params.statuses
        status = statuses[min(self.index, len(statuses) - 1)]
        self.index += 1
        self.say(f"tick {self.ticks}: {status}")
        return _STATUS[status]


@dataclass
class WriteValueParams:
    """Parameters of WriteValue.

    Attributes:
        value: what it writes on its port `out` every tick.
    """

    value: float = 1.0


class WriteValue(AFIBehaviour):
    """Write `value` on port `out`; SUCCESS."""

    Params = WriteValueParams
    WRITES = {"out": "the configured value"}

    def update(self) -> Status:
        self.bb.out = self.params.value
        self.say(f"wrote {self.params.value}")
        return Status.SUCCESS


class ReadValue(AFIBehaviour):
    """Read port `inp` and remember what it saw; SUCCESS when something was there, else FAILURE."""

    READS = {"inp": "any value"}

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.seen: list[Any] = []

    def update(self) -> Status:
        value = self.read("inp")
        self.seen.append(value)
        self.say(f"read {value!r}")
        return Status.FAILURE if value is None else Status.SUCCESS


@dataclass
class UsePluginsParams:
    """Parameters of UsePlugins.

    Attributes:
        vla: a VLA instance.
        subfields: subfield instance -> weight.
        perceptions: perception instances.
    """

    vla: str = plugin_ref("vla", "vla")
    subfields: dict[str, float] = plugin_refs("subfield", dict)
    perceptions: list[str] = plugin_refs("perception", list)


class UsePlugins(AFIBehaviour):
    """Look its plugin instances up in the context; SUCCESS."""

    Params = UsePluginsParams

    def update(self) -> Status:
        vla = self.context.plugin(self.params.vla, "vla")
        fields = [self.context.plugin(s, "subfield") for s in self.params.subfields]
        self.say(f"vla {type(vla).__name__}, {len(fields)} subfield(s)")
        return Status.SUCCESS


@dataclass
class CheckedParams:
    """Parameters of Checked (validated like a real behaviour's).

    Attributes:
        radius_m: a positive radius.
        mode: fast or slow.
        count: a whole number of at least 1.
    """

    radius_m: float = 0.1
    mode: Literal["fast", "slow"] = "fast"
    count: int = 1

    def __post_init__(self) -> None:
        if self.radius_m <= 0:
            raise ValueError(f"radius_m must be positive, got {self.radius_m}")
        if self.count < 1:
            raise ValueError(f"count must be at least 1, got {self.count}")


class Checked(AFIBehaviour):
    """Parameters with validation; SUCCESS."""

    Params = CheckedParams

    def update(self) -> Status:
        self.say(f"radius {self.params.radius_m} m")
        return Status.SUCCESS


TREEFILE_BEHAVIOURS: dict[str, type[AFIBehaviour]] = {
    cls.__name__: cls for cls in (CountTicks, ReturnStatus, WriteValue, ReadValue, UsePlugins, Checked)
}


@dataclass
class FakeVLAConfig:
    """Parameters of the fake VLA.

    Attributes:
        noise_std: initial noise, at least 0.
        chunk_length: H.
    """

    noise_std: float = 1.0
    chunk_length: int = 4

    def __post_init__(self) -> None:
        if self.noise_std < 0:
            raise ValueError(f"noise_std must be >= 0, got {self.noise_std}")


class FakeVLA:
    def __init__(self, config: FakeVLAConfig) -> None:
        CREATED.append(type(self).__name__)
        self.config = config
        self.chunk_length = config.chunk_length


@dataclass
class FakeSubfieldConfig:
    """Parameters of the fake subfield.

    Attributes:
        sigma_m: spread.
    """

    sigma_m: float = 0.05


class FakeSubfield:
    def __init__(self, config: FakeSubfieldConfig | None) -> None:
        CREATED.append(type(self).__name__)
        self.config = config


@dataclass
class FakeRobotConfig:
    """Parameters of the fake robot.

    Attributes:
        control_rate_hz: ticks per second.
    """

    control_rate_hz: float = 10.0


class FakeRobot:
    def __init__(self, config: FakeRobotConfig) -> None:
        CREATED.append(type(self).__name__)
        self.control_rate_hz = config.control_rate_hz


class FakePerception:
    def __init__(self, config: None) -> None:
        CREATED.append(type(self).__name__)
        self.config = config


def _broken(config: Any) -> Any:
    raise FileNotFoundError("checkpoint /nowhere/model.safetensors does not exist")


class _TreefilePluginDoubles:
    """Hook implementations registering the fake plugins (as a third-party package would)."""

    @hookimpl
    def afi_vla_backbones(self) -> list[PluginSpec]:
        return [
            PluginSpec("fake_vla", FakeVLA, FakeVLAConfig, "A VLA double."),
            PluginSpec("broken_vla", _broken, None, "A VLA whose factory fails."),
        ]

    @hookimpl
    def afi_affordance_subfields(self) -> list[PluginSpec]:
        return [
            PluginSpec("fake_target", FakeSubfield, FakeSubfieldConfig, "A subfield double."),
            PluginSpec("fake_obstacles", FakeSubfield, None, "A subfield double without parameters."),
        ]

    @hookimpl
    def afi_robot_drivers(self) -> list[PluginSpec]:
        return [PluginSpec("fake_robot", FakeRobot, FakeRobotConfig, "A robot double.")]

    @hookimpl
    def afi_perception_models(self) -> list[PluginSpec]:
        return [PluginSpec("fake_perception", FakePerception, None, "A perception double.")]


TREEFILE_PLUGINS = _TreefilePluginDoubles()


def treefile_registry() -> PluginRegistry:
    """A registry with only the fake plugins above."""
    return PluginRegistry(load_entry_points=False, extra_modules=[("tests.doubles", TREEFILE_PLUGINS)])


# =====================================================================================================
# (end of tree-file doubles)
# =====================================================================================================
