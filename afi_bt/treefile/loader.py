"""Load and validate YAML tree files into a TreeDefinition, reporting every error with file, line and column."""

from __future__ import annotations

import copy
import dataclasses
import glob
import importlib.resources
import re
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from afi_bt.params import ParameterError, build_params
from afi_bt.treefile.definition import (
    NODE_KINDS,
    SUPPORTED_VERSIONS,
    EpisodeSettings,
    NodeDef,
    PluginDef,
    TreeDefinition,
)
from afi_bt.treefile.errors import SourcePos, TreeError, TreeFileError, closest
from afi_bt.treefile.source import PosDict, PosList, display_path, load_yaml, pos_of

TOP_KEYS = ("afi_tree", "name", "description", "include", "plugins", "episode", "tree")
PLUGIN_KEYS = ("kind", "type", "params")
BEHAVIOUR_KEYS = ("behaviour", "name", "params", "remap")
SUBTREE_KEYS = ("subtree", "name")
#: Every word that can start a node.
NODE_TYPE_WORDS = ("behaviour", "subtree", *NODE_KINDS)
_ID_RE = re.compile(r"^[A-Za-z_][A-Za-z0-9_\-]*$")
_YAML_SUFFIXES = (".yaml", ".yml")


# -- finding tree files ----------------------------------------------------------------------------------------


def shipped_trees() -> dict[str, Path]:
    """The trees shipped in `afi_bt.trees`: name (path below the package without `.yaml`) -> file."""
    root = importlib.resources.files("afi_bt.trees")
    base = Path(str(root))
    if not base.is_dir():
        return {}
    out = {}
    for path in sorted(base.rglob("*.yaml")):
        out[path.relative_to(base).with_suffix("").as_posix()] = path
    return out


def resolve_tree_path(name_or_path: str | Path) -> Path:
    """An existing file path as is, else the shipped tree of that name (`afi` -> afi_bt/trees/afi.yaml).

    Raises:
        TreeFileError: neither a file nor a shipped tree; the error lists the shipped names, closest first.
    """
    path = Path(name_or_path).expanduser()
    if path.is_file():
        return path
    shipped = shipped_trees()
    name = str(name_or_path)
    for suffix in _YAML_SUFFIXES:
        name = name.removesuffix(suffix)
    if name in shipped:
        return shipped[name]
    what = "is a directory, not a tree file" if path.is_dir() else "is neither a file nor a shipped tree"
    raise TreeFileError(
        [TreeError(str(name_or_path), 0, 0, None, f"'{name_or_path}' {what}", tuple(closest(name, shipped)))]
    )


def _resolve_relative(value: str, including: Path) -> Path | None:
    """An include or subtree reference: relative to the including file (with or without .yaml), else shipped."""
    candidates = [including.parent / value]
    if not value.endswith(_YAML_SUFFIXES):
        candidates.append(including.parent / f"{value}.yaml")
    for candidate in candidates:
        if candidate.is_file():
            return candidate
    name = value
    for suffix in _YAML_SUFFIXES:
        name = name.removesuffix(suffix)
    return shipped_trees().get(name)


def _reference_choices(value: str, including: Path) -> list[str]:
    """Tree files beside `including` and shipped tree names, closest to `value` first."""
    local = [p.name for p in including.parent.glob("*.yaml") if p.resolve() != including.resolve()]
    return closest(value, local + list(shipped_trees()))


# -- helpers ---------------------------------------------------------------------------------------------------


def _type_word(value: Any) -> str:
    if isinstance(value, Mapping):
        return "a mapping"
    if isinstance(value, list):
        return "a list"
    if value is None:
        return "nothing"
    if isinstance(value, bool):
        return f"the boolean {value}"
    if isinstance(value, int | float):
        return f"the number {value}"
    return f"the text '{value}'"


def _plugin_ref_fields(cls: type | None) -> list[dataclasses.Field[Any]]:
    if cls is None or not dataclasses.is_dataclass(cls):
        return []
    return [f for f in dataclasses.fields(cls) if f.metadata.get("plugin_kind")]


@dataclass
class _FileResult:
    """What one file contributes: its definition parts (positions point into it)."""

    path: Path
    file: str
    name: str
    description: str
    version: int
    plugins: dict[str, PluginDef]
    plugin_files: dict[str, str]
    episode: dict[str, Any]
    root: NodeDef | None
    includes: dict[str, Path] = field(default_factory=dict)
    files: list[Path] = field(default_factory=list)


class _Session:
    """One load: the behaviour table, the registry, the include stack and cache, and the errors found."""

    def __init__(self, behaviours: Mapping[str, type], registry: Any) -> None:
        self.behaviours = dict(behaviours)
        self.registry = registry
        self.errors: list[TreeError] = []
        self.cache: dict[Path, _FileResult | None] = {}
        # Plugin ids whose definition had errors: references to them are not reported again.
        self.broken_plugins: set[str] = set()

    def error(self, pos: SourcePos, key: str | None, message: str, choices: Iterable[str] = ()) -> None:
        self.errors.append(TreeError.at(pos, key, message, choices))

    # -- files ---------------------------------------------------------------------------------------------

    def load_file(self, path: Path, stack: tuple[Path, ...]) -> _FileResult | None:
        resolved = path.resolve()
        if resolved in self.cache:
            return self.cache[resolved]
        try:
            data = load_yaml(path)
        except TreeFileError as exc:
            self.errors.extend(exc.errors)
            self.cache[resolved] = None
            return None
        result = self._file(path, data, (*stack, resolved))
        self.cache[resolved] = result
        return result

    def _file(self, path: Path, data: Any, stack: tuple[Path, ...]) -> _FileResult | None:
        file = display_path(path)
        top = SourcePos(file, 1, 1)
        if not isinstance(data, PosDict):
            self.error(
                pos_of(data, top),
                None,
                f"a tree file is a mapping (afi_tree:, plugins:, tree:, ...), not {_type_word(data)}",
            )
            return None
        for key in data:
            if key not in TOP_KEYS:
                self.error(
                    data.pos_of_key(key), key, f"unknown top-level key '{key}'", closest(key, TOP_KEYS)
                )
        version = self._version(data, top)
        name = self._text(data, "name", path.stem)
        description = self._text(data, "description", "")
        result = _FileResult(path, file, name, description, version, {}, {}, PosDict(top), None, files=[path])

        included: list[tuple[_FileResult, SourcePos]] = []
        aliases = self._includes(data, path, stack, result, included)
        result.plugins = self._plugins(data)
        result.plugin_files = {pid: file for pid in result.plugins}
        if "episode" in data:
            result.episode = self._episode(data["episode"], data.pos_of_value("episode"))
        if "tree" not in data:
            self.error(top, "tree", "missing required key 'tree' (the root node)")
        else:
            result.root = self._node(data["tree"], data.pos_of_value("tree"), path, stack, aliases, included)
        for other, include_pos in included:
            self._merge_plugins(result, other, include_pos)
            for extra in other.files:
                if extra not in result.files:
                    result.files.append(extra)
        return result

    def _version(self, data: PosDict, top: SourcePos) -> int:
        supported = [str(v) for v in SUPPORTED_VERSIONS]
        if "afi_tree" not in data:
            self.error(
                top,
                "afi_tree",
                "missing required key 'afi_tree' (the format version: afi_tree: 1)",
                supported,
            )
            return SUPPORTED_VERSIONS[-1]
        version = data["afi_tree"]
        if isinstance(version, bool) or version not in SUPPORTED_VERSIONS:
            self.error(
                data.pos_of_value("afi_tree"),
                "afi_tree",
                f"unknown tree format version {version!r}; this afi-bt reads version {', '.join(supported)}",
                supported,
            )
            return SUPPORTED_VERSIONS[-1]
        return int(version)

    def _text(self, data: PosDict, key: str, default: str) -> str:
        if key not in data:
            return default
        value = data[key]
        if not isinstance(value, str):
            self.error(data.pos_of_value(key), key, f"'{key}' must be text, got {_type_word(value)}")
            return default
        return value

    def _mapping(self, value: Any, pos: SourcePos, key: str, what: str) -> PosDict | None:
        """`value` if it is a mapping (None: an empty one), else an error."""
        if value is None:
            return PosDict(pos)
        if not isinstance(value, PosDict):
            self.error(pos, key, f"'{key}' must be a mapping of {what}, got {_type_word(value)}")
            return None
        return value

    # -- include ---------------------------------------------------------------------------------------------

    def _includes(
        self,
        data: PosDict,
        path: Path,
        stack: tuple[Path, ...],
        result: _FileResult,
        included: list[tuple[_FileResult, SourcePos]],
    ) -> dict[str, _FileResult | None]:
        aliases: dict[str, _FileResult | None] = {}
        if "include" not in data:
            return aliases
        section = self._mapping(
            data["include"], data.pos_of_value("include"), "include", "alias -> tree file"
        )
        if section is None:
            return aliases
        for alias, value in section.items():
            value_pos = section.pos_of_value(alias)
            if not _ID_RE.match(alias):
                self.error(
                    section.pos_of_key(alias),
                    alias,
                    f"include alias '{alias}' must be a word (letters, digits, _ and -)",
                )
                continue
            if not isinstance(value, str):
                self.error(
                    value_pos, alias, f"include '{alias}' must name a tree file, got {_type_word(value)}"
                )
                aliases[alias] = None
                continue
            other = self._include(value, value_pos, alias, path, stack)
            aliases[alias] = other
            if other is not None:
                result.includes[alias] = other.path
                included.append((other, value_pos))
        return aliases

    def _include(
        self, value: str, pos: SourcePos, key: str, path: Path, stack: tuple[Path, ...]
    ) -> _FileResult | None:
        target = _resolve_relative(value, path)
        if target is None:
            self.error(
                pos,
                key,
                f"included tree file '{value}' not found (looked beside {display_path(path)} and among the shipped trees)",
                _reference_choices(value, path),
            )
            return None
        resolved = target.resolve()
        if resolved in stack:
            cycle = [display_path(p) for p in stack[stack.index(resolved) :]] + [display_path(target)]
            self.error(pos, key, f"include cycle: {' -> '.join(cycle)}")
            return None
        return self.load_file(target, stack)

    # -- plugins ---------------------------------------------------------------------------------------------

    def _plugins(self, data: PosDict) -> dict[str, PluginDef]:
        out: dict[str, PluginDef] = {}
        if "plugins" not in data:
            return out
        section = self._mapping(
            data["plugins"], data.pos_of_value("plugins"), "plugins", "instance id -> plugin"
        )
        if section is None:
            return out
        for pid, spec in section.items():
            plugin = self._plugin(pid, spec, section.pos_of_key(pid), section.pos_of_value(pid))
            if plugin is not None:
                out[pid] = plugin
            else:
                self.broken_plugins.add(pid)
        return out

    def _plugin(self, pid: str, spec: Any, key_pos: SourcePos, pos: SourcePos) -> PluginDef | None:
        if not _ID_RE.match(pid):
            self.error(key_pos, pid, f"plugin instance id '{pid}' must be a word (letters, digits, _ and -)")
            return None
        if not isinstance(spec, PosDict):
            self.error(
                pos,
                pid,
                f"plugin '{pid}' must be a mapping {{kind: ..., type: ..., params: {{...}}}}, got {_type_word(spec)}",
            )
            return None
        ok = True
        for key in spec:
            if key not in PLUGIN_KEYS:
                self.error(
                    spec.pos_of_key(key),
                    key,
                    f"unknown key '{key}' in plugin '{pid}'",
                    closest(key, PLUGIN_KEYS),
                )
                ok = False
        for key in ("kind", "type"):
            if key not in spec:
                self.error(spec.pos, key, f"plugin '{pid}' is missing required key '{key}'")
                ok = False
            elif not isinstance(spec[key], str):
                self.error(
                    spec.pos_of_value(key),
                    key,
                    f"'{key}' of plugin '{pid}' must be text, got {_type_word(spec[key])}",
                )
                ok = False
        if not ok:
            return None
        kind, type_ = spec["kind"], spec["type"]
        kinds = list(self.registry.kinds())
        if kind not in kinds:
            self.error(
                spec.pos_of_value("kind"), "kind", f"unknown plugin kind '{kind}'", closest(kind, kinds)
            )
            return None
        names = list(self.registry.names(kind))
        if type_ not in names:
            self.error(
                spec.pos_of_value("type"),
                "type",
                f"unknown {kind} plugin '{type_}'"
                + ("" if names else " (no plugin of this kind is installed)"),
                closest(type_, names),
            )
            return None
        raw = spec.get("params")
        params = self._mapping(raw, spec.pos_of_value("params"), "params", "parameter -> value")
        if params is None:
            return None
        config_cls = self.registry.get(kind, type_).spec.config_cls
        config, ok = self._params(
            config_cls,
            params,
            f"{kind} plugin '{type_}' ({pid})",
            spec.pos_of_value("params") if "params" in spec else spec.pos,
            lambda values: self.registry.build_config(kind, type_, values),
        )
        if not ok:
            return None
        return PluginDef(pid, kind, type_, params, config, key_pos)

    def _merge_plugins(self, result: _FileResult, other: _FileResult, include_pos: SourcePos) -> None:
        for pid, plugin in other.plugins.items():
            mine = result.plugins.get(pid)
            if mine is None:
                result.plugins[pid] = plugin
                result.plugin_files[pid] = other.plugin_files[pid]
            elif not mine.same_definition(plugin):
                self.error(
                    mine.pos if result.plugin_files[pid] == result.file else include_pos,
                    pid,
                    f"plugin instance '{pid}' is defined differently in {mine.pos} and {plugin.pos}; "
                    "rename one of them or make the definitions equal",
                )

    # -- parameters ------------------------------------------------------------------------------------------

    def _params(
        self,
        cls: type | None,
        raw: PosDict,
        owner: str,
        pos: SourcePos,
        build: Callable[[dict[str, Any]], Any] | None = None,
    ) -> tuple[Any, bool]:
        """Validate `raw` against dataclass `cls`; report every unknown key, missing key and bad value found."""
        if cls is None:
            for key in raw:
                self.error(raw.pos_of_key(key), key, f"{owner} takes no parameters")
            return None, not raw
        if build is None:
            build = lambda values: build_params(cls, values)  # noqa: E731
        fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
        ok = True
        values: dict[str, Any] = {}
        for key, value in raw.items():
            if key in fields:
                values[key] = value
            else:
                self.error(
                    raw.pos_of_key(key),
                    key,
                    f"unknown parameter '{key}' for {owner}",
                    closest(key, fields),
                )
                ok = False
        for name, f in fields.items():
            if (
                name not in raw
                and f.default is dataclasses.MISSING
                and f.default_factory is dataclasses.MISSING
            ):
                self.error(pos, name, f"{owner} is missing required key '{name}'")
                ok = False
        if not ok:
            return None, False
        type_errors = 0
        while True:
            try:
                return build(values), type_errors == 0
            except ParameterError as exc:
                wrapped = exc.__cause__ is not None  # raised by the dataclass' own validation
                if wrapped and type_errors:
                    return None, False  # the other values were not all read; its complaint may be spurious
                bad = exc.key if exc.key in values else None
                if wrapped:
                    message = f"invalid parameters for {owner}: {exc.__cause__}"
                elif exc.choices and bad is not None:
                    message = f"{owner}: parameter '{bad}' cannot be {values[bad]!r}"
                else:
                    message = f"{owner}: {exc}"
                self.error(raw.pos_of_value(bad) if bad is not None else pos, exc.key, message, exc.choices)
                if wrapped or bad is None:
                    return None, False
                del values[bad]
                type_errors += 1

    # -- episode ---------------------------------------------------------------------------------------------

    def _episode(self, value: Any, pos: SourcePos) -> PosDict:
        section = self._mapping(value, pos, "episode", "setting -> value")
        if section is None:
            return PosDict(pos)
        config, ok = self._params(EpisodeSettings, section, "episode", section.pos)
        if not ok:
            return PosDict(pos)
        out = PosDict(section.pos)
        out.update({key: getattr(config, key) for key in section})
        out.key_pos, out.value_pos = dict(section.key_pos), dict(section.value_pos)
        return out

    # -- nodes -----------------------------------------------------------------------------------------------

    def _node(
        self,
        value: Any,
        pos: SourcePos,
        path: Path,
        stack: tuple[Path, ...],
        aliases: dict[str, _FileResult | None],
        included: list[tuple[_FileResult, SourcePos]],
    ) -> NodeDef | None:
        if not isinstance(value, PosDict):
            hint = ""
            if isinstance(value, str) and value in self.behaviours:
                hint = f"; write `behaviour: {value}`"
            self.error(
                pos,
                None,
                f"expected a node (a mapping such as `behaviour: Name` or `sequence: {{...}}`), got {_type_word(value)}{hint}",
            )
            return None
        kinds = [key for key in value if key in NODE_TYPE_WORDS]
        if not kinds:
            unknown = [key for key in value if key not in ("name", "params", "remap")]
            if unknown:
                key = unknown[0]
                hint = f"; write `behaviour: {key}`" if key in self.behaviours else ""
                self.error(
                    value.pos_of_key(key),
                    key,
                    f"unknown node type '{key}'{hint}",
                    closest(key, NODE_TYPE_WORDS),
                )
            else:
                self.error(
                    value.pos,
                    None,
                    "a node needs a type: behaviour:, subtree:, or a composite or decorator",
                    NODE_TYPE_WORDS,
                )
            return None
        if len(kinds) > 1:
            self.error(
                value.pos_of_key(kinds[1]),
                kinds[1],
                f"a node has one type, but this one has both '{kinds[0]}' and '{kinds[1]}'",
            )
            return None
        kind = kinds[0]
        if kind == "behaviour":
            return self._behaviour(value)
        if kind == "subtree":
            return self._subtree(value, path, stack, aliases, included)
        return self._composite(kind, value, path, stack, aliases, included)

    def _behaviour(self, value: PosDict) -> NodeDef | None:
        ok = True
        for key in value:
            if key not in BEHAVIOUR_KEYS:
                self.error(
                    value.pos_of_key(key),
                    key,
                    f"unknown key '{key}' in a behaviour node",
                    closest(key, BEHAVIOUR_KEYS),
                )
                ok = False
        class_name = value["behaviour"]
        if not isinstance(class_name, str):
            self.error(
                value.pos_of_value("behaviour"),
                "behaviour",
                f"behaviour must be a class name, got {_type_word(class_name)}",
            )
            return None
        cls = self.behaviours.get(class_name)
        if cls is None:
            self.error(
                value.pos_of_value("behaviour"),
                "behaviour",
                f"unknown behaviour '{class_name}'",
                closest(class_name, self.behaviours),
            )
            return None
        name = self._node_name(value, class_name)
        params = self._mapping(
            value.get("params"), value.pos_of_value("params"), "params", "parameter -> value"
        )
        config = None
        if params is None:
            ok = False
        else:
            config, params_ok = self._params(
                getattr(cls, "Params", None),
                params,
                f"behaviour '{name}' ({class_name})",
                value.pos_of_value("params") if "params" in value else value.pos,
            )
            ok = ok and params_ok
        remap = self._remap(cls, value, name)
        if remap is None or not ok or params is None:
            return None
        return NodeDef(
            kind="behaviour",
            name=name,
            pos=value.pos,
            behaviour=class_name,
            cls=cls,
            params=params,
            config=config,
            remap=remap,
            explicit_name="name" in value,
        )

    def _remap(self, cls: type, value: PosDict, name: str) -> dict[str, str] | None:
        section = self._mapping(
            value.get("remap"), value.pos_of_value("remap"), "remap", "port -> blackboard key"
        )
        if section is None:
            return None
        ports = [*getattr(cls, "READS", {}), *getattr(cls, "WRITES", {})]
        ok = True
        out = {}
        for port, key in section.items():
            if port not in ports:
                self.error(
                    section.pos_of_key(port),
                    port,
                    f"behaviour '{name}' ({cls.__name__}) has no port '{port}'"
                    + ("" if ports else " (it has no ports)"),
                    closest(port, ports),
                )
                ok = False
            elif not isinstance(key, str) or not key.strip("/"):
                self.error(
                    section.pos_of_value(port),
                    port,
                    f"port '{port}' must be remapped to a blackboard key such as /afi/{port}, got {_type_word(key)}",
                )
                ok = False
            else:
                out[port] = key
        return out if ok else None

    def _node_name(self, value: PosDict, default: str) -> str:
        if "name" not in value:
            return default
        name = value["name"]
        if not isinstance(name, str | int | float) or isinstance(name, bool) or not str(name).strip():
            self.error(
                value.pos_of_value("name"), "name", f"a node name must be text, got {_type_word(name)}"
            )
            return default
        return str(name)

    def _subtree(
        self,
        value: PosDict,
        path: Path,
        stack: tuple[Path, ...],
        aliases: dict[str, _FileResult | None],
        included: list[tuple[_FileResult, SourcePos]],
    ) -> NodeDef | None:
        for key in value:
            if key not in SUBTREE_KEYS:
                self.error(
                    value.pos_of_key(key),
                    key,
                    f"unknown key '{key}' in a subtree node",
                    closest(key, SUBTREE_KEYS),
                )
                return None
        ref = value["subtree"]
        ref_pos = value.pos_of_value("subtree")
        if not isinstance(ref, str):
            self.error(
                ref_pos,
                "subtree",
                f"subtree must name an include alias or a tree file, got {_type_word(ref)}",
            )
            return None
        if ref in aliases:
            other = aliases[ref]
            if other is None:
                return None  # the include itself was reported
        else:
            target = _resolve_relative(ref, path)
            if target is None:
                self.error(
                    ref_pos,
                    "subtree",
                    f"unknown subtree '{ref}': not an alias under include: and no such tree file",
                    closest(ref, aliases) + [c for c in _reference_choices(ref, path) if c not in aliases],
                )
                return None
            other = self._include(ref, ref_pos, "subtree", path, stack)
            if other is None:
                return None
            included.append((other, ref_pos))
        if other.root is None:
            return None
        node = copy.deepcopy(other.root)
        node.subtree = ref
        if "name" in value:
            node.name = self._node_name(value, node.name)
            node.explicit_name = True
        return node

    def _composite(
        self,
        kind_name: str,
        value: PosDict,
        path: Path,
        stack: tuple[Path, ...],
        aliases: dict[str, _FileResult | None],
        included: list[tuple[_FileResult, SourcePos]],
    ) -> NodeDef | None:
        kind = NODE_KINDS[kind_name]
        child_key = "children" if kind.category == "composite" else "child"
        options = _option_names(kind.options)
        for key in value:
            if key == kind_name:
                continue
            if key in ("name", "children", "child", *options):
                message = (
                    f"'{key}' belongs inside the `{kind_name}:` mapping (indent it below `{kind_name}:`)"
                )
            else:
                message = f"unknown key '{key}' beside '{kind_name}'"
            self.error(value.pos_of_key(key), key, message)
            return None
        body_pos = value.pos_of_value(kind_name)
        body = self._mapping(
            value[kind_name], body_pos, kind_name, f"the {kind_name}'s name, {child_key} and options"
        )
        if body is None:
            return None
        allowed = ["name", child_key, *options]
        raw_options = PosDict(body.pos)
        for key, item in body.items():
            if key in options:
                raw_options[key] = item
                raw_options.key_pos[key] = body.pos_of_key(key)
                raw_options.value_pos[key] = body.pos_of_value(key)
            elif key not in ("name", child_key):
                hint = ""
                if key in ("child", "children"):
                    hint = f"; a {kind.category} has `{child_key}:`"
                self.error(
                    body.pos_of_key(key),
                    key,
                    f"unknown key '{key}' in {kind_name}{hint}",
                    closest(key, allowed),
                )
        name = self._node_name(body, kind_name.replace("_", " ").title())
        config, _ = self._params(kind.options, raw_options, f"{kind_name} '{name}'", body.pos)
        children: list[NodeDef] = []
        if child_key not in body:
            self.error(body.pos, child_key, f"{kind_name} '{name}' is missing required key '{child_key}'")
            return None
        raw_children = body[child_key]
        children_pos = body.pos_of_value(child_key)
        if kind.category == "decorator":
            child = self._node(raw_children, children_pos, path, stack, aliases, included)
            if child is None:
                return None
            children.append(child)
        else:
            if not isinstance(raw_children, PosList) or not raw_children:
                self.error(
                    children_pos,
                    "children",
                    f"children of {kind_name} '{name}' must be a non-empty list of nodes (`- behaviour: ...`), got {_type_word(raw_children)}",
                )
                return None
            # A child with errors is left out (its errors are reported) so the rest is still checked.
            for index, item in enumerate(raw_children):
                child = self._node(item, raw_children.pos_of_item(index), path, stack, aliases, included)
                if child is not None:
                    children.append(child)
            if len(children) == len(raw_children) and config is not None and kind_name == "parallel":
                if config.policy == "success_on_selected":
                    self._check_selected(raw_options, config.selected, children, name)
        return NodeDef(
            kind=kind_name,
            name=name,
            pos=value.pos,
            params=raw_options,
            config=config,
            children=children,
            explicit_name="name" in body,
        )

    def _check_selected(self, raw: PosDict, selected: list[str], children: list[NodeDef], name: str) -> None:
        names = [c.name for c in children]
        items = raw.get("selected")
        for index, wanted in enumerate(selected):
            pos = items.pos_of_item(index) if isinstance(items, PosList) else raw.pos_of_value("selected")
            count = names.count(wanted)
            if count == 0:
                self.error(
                    pos,
                    "selected",
                    f"parallel '{name}' has no child named '{wanted}'",
                    closest(wanted, names),
                )
            elif count > 1:
                self.error(
                    pos,
                    "selected",
                    f"parallel '{name}' has {count} children named '{wanted}'; give them distinct names",
                )

    # -- references to plugin instances (checked once the whole tree is known) --------------------------------

    def check_plugin_refs(self, definition: TreeDefinition) -> None:
        for node in definition.root.walk():
            if node.kind == "behaviour" and node.config is not None:
                for f in _plugin_ref_fields(node.cls and getattr(node.cls, "Params", None)):
                    self._check_ref(
                        definition,
                        f,
                        getattr(node.config, f.name),
                        node.params,
                        node.pos,
                        f"behaviour '{node.name}' parameter",
                    )
        episode = definition.episode
        episode_pos = pos_of(episode, SourcePos(display_path(definition.path)))
        for f in _plugin_ref_fields(EpisodeSettings):
            if episode.get(f.name) is not None:
                self._check_ref(definition, f, episode[f.name], episode, episode_pos, "episode setting")

    def _check_ref(
        self,
        definition: TreeDefinition,
        f: dataclasses.Field[Any],
        value: Any,
        params: Mapping[str, Any],
        node_pos: SourcePos,
        owner: str,
    ) -> None:
        kind = f.metadata["plugin_kind"]
        given = params.get(f.name)
        given_pos = (
            params.pos_of_value(f.name) if isinstance(params, PosDict) and f.name in params else node_pos
        )
        refs: list[tuple[str, SourcePos]] = []
        if isinstance(value, str):
            refs = [(value, given_pos)] if value else []
        elif isinstance(value, list | tuple):
            refs = [
                (item, given.pos_of_item(i) if isinstance(given, PosList) else given_pos)
                for i, item in enumerate(value)
            ]
        elif isinstance(value, Mapping):
            refs = [
                (item, given.pos_of_key(item) if isinstance(given, PosDict) else given_pos) for item in value
            ]
        of_kind = [pid for pid, p in definition.plugins.items() if p.kind == kind]
        for ref, pos in refs:
            if not isinstance(ref, str):
                self.error(
                    pos,
                    f.name,
                    f"{owner} '{f.name}' must name {kind} plugin instances, got {_type_word(ref)}",
                )
                continue
            plugin = definition.plugins.get(ref)
            if plugin is None and ref in self.broken_plugins:
                continue
            default = "" if f.name in params else " (its default)"
            if plugin is None:
                hint = "" if of_kind else f"; declare one under plugins: with kind: {kind}"
                self.error(
                    pos,
                    f.name,
                    f"{owner} '{f.name}' names {kind} plugin instance '{ref}'{default}, which is not declared under plugins:{hint}",
                    closest(ref, of_kind),
                )
            elif plugin.kind != kind:
                self.error(
                    pos,
                    f.name,
                    f"{owner} '{f.name}' names '{ref}'{default}, a {plugin.kind} plugin; it needs a {kind} plugin",
                    closest(ref, of_kind),
                )


def _option_names(options: type | None) -> list[str]:
    if options is None:
        return []
    return [f.name for f in dataclasses.fields(options) if f.init]


# -- public API ------------------------------------------------------------------------------------------------


def default_behaviours() -> dict[str, type]:
    """The real behaviour table, `afi_bt.behaviours.BEHAVIOURS` (imported on first use; it imports no torch)."""
    from afi_bt.behaviours import BEHAVIOURS

    return dict(BEHAVIOURS)


def _default_registry() -> Any:
    from afi_bt.registry import default_registry

    return default_registry()


def _dedupe(errors: list[TreeError]) -> list[TreeError]:
    seen: set[TreeError] = set()
    out = []
    for error in errors:
        if error not in seen:
            seen.add(error)
            out.append(error)
    return out


def load_tree(
    path_or_name: str | Path,
    behaviours: Mapping[str, type] | None = None,
    registry: Any = None,
) -> TreeDefinition:
    """Read, validate and assemble a tree file (a path, or a shipped tree's name such as "afi").

    Nothing is built: plugin parameters are validated with `registry.build_config`, behaviour parameters with
    their `Params` dataclass.

    Args:
        path_or_name: the tree file, or the name of a tree shipped in `afi_bt.trees`.
        behaviours: behaviour class name -> class (default: `afi_bt.behaviours.BEHAVIOURS`).
        registry: the plugin registry (default: the installed plugins).

    Raises:
        TreeFileError: with every error found (file, line, column, key, message, choices).
    """
    path = resolve_tree_path(path_or_name)
    behaviours = default_behaviours() if behaviours is None else behaviours
    registry = _default_registry() if registry is None else registry
    session = _Session(behaviours, registry)
    result = session.load_file(path, ())
    if result is None or result.root is None:
        raise TreeFileError(
            _dedupe(session.errors) or [TreeError(display_path(path), 0, 0, None, "invalid tree")]
        )
    definition = TreeDefinition(
        name=result.name,
        description=result.description,
        path=path,
        version=result.version,
        plugins=result.plugins,
        episode=result.episode,
        root=result.root,
        includes=result.includes,
        files=result.files,
        behaviours=dict(behaviours),
        registry=registry,
    )
    session.check_plugin_refs(definition)
    if session.errors:
        raise TreeFileError(_dedupe(session.errors))
    return definition


def check_definition(definition: TreeDefinition) -> list[TreeError]:
    """Re-run the checks that span the whole tree (plugin references) on an edited definition."""
    session = _Session(definition.behaviours, definition.registry)
    session.check_plugin_refs(definition)
    return _dedupe(session.errors)


def expand_paths(paths: Iterable[str]) -> tuple[list[str], list[TreeError]]:
    """Expand globs (`trees/*.yaml`, `trees/**/*.yaml`); a pattern matching nothing is an error."""
    out: list[str] = []
    errors: list[TreeError] = []
    for pattern in paths:
        if glob.has_magic(pattern):
            matches = sorted(glob.glob(pattern, recursive=True))
            if not matches:
                errors.append(TreeError(pattern, 0, 0, None, f"no file matches '{pattern}'"))
            out.extend(matches)
        else:
            out.append(pattern)
    return out, errors


def validate_files(
    paths: Iterable[str | Path],
    behaviours: Mapping[str, type] | None = None,
    registry: Any = None,
) -> list[TreeError]:
    """Every error of every tree file in `paths` (paths, globs or shipped names); empty when all are valid."""
    expanded, errors = expand_paths(str(p) for p in paths)
    if not expanded and not errors:
        return errors
    behaviours = default_behaviours() if behaviours is None else behaviours
    registry = _default_registry() if registry is None else registry
    for item in expanded:
        try:
            load_tree(item, behaviours, registry)
        except TreeFileError as exc:
            errors.extend(exc.errors)
    return _dedupe(errors)
