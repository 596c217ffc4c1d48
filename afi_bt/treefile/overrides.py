"""`--set path=value` overrides of a loaded tree: plugin parameters, episode settings, node parameters by name.

Paths (values are read as YAML: `1.5`, `true`, `[0.1, 0.2]`, `text`):
    plugins.<instance id>.params.<parameter>[.<key>...]   a plugin parameter (nested keys edit a mapping)
    plugins.<instance id>.type                            swap the registered plugin (its defaults; params reset)
    episode.<setting>                                     an `episode:` setting
    tree.<node name>.params.<parameter>[.<key>...]        a behaviour parameter, the node found by its `name:`
    tree.<node name>.remap.<port>                         rewire a behaviour port
    tree.<node name>.<option>                             a composite's or decorator's option (memory, num_failures)
A node name may contain dots and spaces (`tree.SAF 2 Hz.params.rate_hz=4`); the longest matching name wins.
"""

from __future__ import annotations

import copy
from collections.abc import Iterable, Mapping
from typing import Any

import yaml

from afi_bt.treefile.definition import NODE_KINDS, NodeDef, PluginDef, TreeDefinition
from afi_bt.treefile.errors import SourcePos, TreeError, TreeFileError, closest
from afi_bt.treefile.loader import _option_names, _Session
from afi_bt.treefile.source import PosDict, pos_of

#: Where override errors say they come from.
OVERRIDE_FILE = "--set"
SECTIONS = ("plugins", "episode", "tree")
_NOWHERE = SourcePos(OVERRIDE_FILE)


class _OverrideFailed(Exception):
    def __init__(self, message: str, choices: Iterable[str] = ()) -> None:
        super().__init__(message)
        self.message = message
        self.choices = list(choices)


def parse_override(text: str) -> tuple[str, Any]:
    """Split `path=value` and read the value as YAML; raises ValueError for text without `=`."""
    path, sep, raw = text.partition("=")
    path = path.strip()
    if not sep or not path:
        raise ValueError(f"override '{text}' must look like path.to.key=value")
    try:
        value = yaml.safe_load(raw) if raw.strip() else None
    except yaml.YAMLError:
        value = raw  # not YAML (e.g. "a: b: c"): take the text as it is
    return path, value


def apply_overrides(
    definition: TreeDefinition,
    overrides: Iterable[str],
    behaviours: Mapping[str, type] | None = None,
    registry: Any = None,
) -> TreeDefinition:
    """A copy of `definition` with every `path=value` override applied and re-validated.

    Args:
        definition: a loaded tree (left unchanged).
        overrides: `path=value` strings (see the module docstring for the paths).
        behaviours: the behaviour table (default: the one the tree was loaded with).
        registry: the plugin registry (default: the one the tree was loaded with).

    Raises:
        TreeFileError: one error per failing override, with the path as key and the valid choices at the
            segment that failed.
    """
    memo: dict[int, Any] = {
        id(definition.registry): definition.registry,
        id(definition.behaviours): definition.behaviours,
    }
    out = copy.deepcopy(definition, memo)
    if behaviours is not None:
        out.behaviours = dict(behaviours)
    if registry is not None:
        out.registry = registry
    errors: list[TreeError] = []
    for text in overrides:
        try:
            path, value = parse_override(text)
        except ValueError as exc:
            errors.append(TreeError(OVERRIDE_FILE, 0, 0, text, str(exc)))
            continue
        try:
            _apply_one(out, path, value)
        except _OverrideFailed as exc:
            errors.append(TreeError(OVERRIDE_FILE, 0, 0, path, f"{text}: {exc.message}", tuple(exc.choices)))
    if errors:
        raise TreeFileError(errors)
    return out


def _apply_one(definition: TreeDefinition, path: str, value: Any) -> None:
    section, _, rest = path.partition(".")
    if section not in SECTIONS:
        raise _OverrideFailed(f"'{section}' is not an override section", closest(section, SECTIONS))
    if not rest:
        raise _OverrideFailed(f"say what to set below '{section}', e.g. {_example(section)}")
    if section == "plugins":
        _override_plugin(definition, rest, value)
    elif section == "episode":
        _override_episode(definition, rest, value)
    else:
        _override_node(definition, rest, value)


def _example(section: str) -> str:
    return {
        "plugins": "plugins.vla.params.noise_std=1.5",
        "episode": "episode.max_steps=100",
        "tree": "tree.<node name>.params.rate_hz=4",
    }[section]


def _session(definition: TreeDefinition) -> _Session:
    return _Session(definition.behaviours, definition.registry)


def _fail_from(session: _Session) -> None:
    """Turn the first error the re-validation found into the override's failure."""
    if session.errors:
        first = session.errors[0]
        raise _OverrideFailed(first.message, first.choices)


def _copy(mapping: Mapping[str, Any], pos: SourcePos) -> PosDict:
    """A shallow copy that keeps the positions of a PosDict (the values an override does not touch)."""
    out = PosDict(pos_of(mapping, pos))
    out.update(mapping)
    if isinstance(mapping, PosDict):
        out.key_pos, out.value_pos = dict(mapping.key_pos), dict(mapping.value_pos)
    return out


def _set_nested(
    params: Mapping[str, Any], keys: list[str], value: Any, defaults: Any, fields: list[str]
) -> PosDict:
    """A copy of `params` with params[k0][k1]... = value; the first key must be one of `fields`."""
    out = _copy(params, _NOWHERE)
    first = keys[0]
    if len(keys) == 1:
        out[first] = value
        return out
    if first not in fields:
        raise _OverrideFailed(f"no parameter '{first}'", closest(first, fields))
    container = out.get(first, getattr(defaults, first, None))
    container = copy.deepcopy(container)
    target = container
    for depth, key in enumerate(keys[1:-1], start=1):
        if not isinstance(target, dict):
            raise _OverrideFailed(f"'{'.'.join(keys[:depth])}' is not a mapping; set it whole instead")
        target = target.setdefault(key, {})
    if not isinstance(target, dict):
        raise _OverrideFailed(f"'{'.'.join(keys[:-1])}' is not a mapping; set it whole instead")
    target[keys[-1]] = value
    out[first] = container
    return out


def _override_plugin(definition: TreeDefinition, rest: str, value: Any) -> None:
    pid, _, what = rest.partition(".")
    plugin = definition.plugins.get(pid)
    if plugin is None:
        raise _OverrideFailed(f"no plugin instance '{pid}'", closest(pid, definition.plugins))
    field_name, _, keys = what.partition(".")
    if (
        field_name not in ("params", "type")
        or (field_name == "params" and not keys)
        or (field_name == "type" and keys)
    ):
        raise _OverrideFailed(
            f"set plugins.{pid}.params.<parameter> or plugins.{pid}.type",
            closest(field_name, ("params", "type")),
        )
    spec = PosDict(plugin.pos)
    spec.update({"kind": plugin.kind, "type": plugin.type, "params": plugin.params})
    if field_name == "type":
        # The old type's parameters mean nothing to the new one: start from its defaults (later overrides in
        # the same list can set its parameters).
        spec["type"] = value
        spec["params"] = PosDict(plugin.pos)
    else:
        registered = definition.registry.get(plugin.kind, plugin.type)
        fields = _fields(registered.spec.config_cls)
        spec["params"] = _set_nested(plugin.params, keys.split("."), value, plugin.config, fields)
    session = _session(definition)
    new = session._plugin(pid, spec, plugin.pos, plugin.pos)
    _fail_from(session)
    assert isinstance(new, PluginDef)
    definition.plugins[pid] = new
    _recheck(definition, lambda: definition.plugins.__setitem__(pid, plugin))


def _override_episode(definition: TreeDefinition, key: str, value: Any) -> None:
    episode = _copy(definition.episode, _NOWHERE)
    episode[key] = value
    session = _session(definition)
    checked = session._episode(episode, episode.pos)
    _fail_from(session)
    old = definition.episode
    definition.episode = checked
    _recheck(definition, lambda: setattr(definition, "episode", old))


def _find_node(definition: TreeDefinition, rest: str) -> tuple[NodeDef, str]:
    nodes = definition.nodes()
    names = sorted({node.name for node in nodes}, key=len, reverse=True)
    for name in names:
        if rest == name:
            raise _OverrideFailed(f"say what to set on node '{name}': tree.{name}.params.<parameter>")
        if rest.startswith(name + "."):
            matches = [node for node in nodes if node.name == name]
            if len(matches) > 1:
                where = ", ".join(str(node.pos) for node in matches)
                raise _OverrideFailed(
                    f"{len(matches)} nodes are named '{name}' ({where}); give them distinct `name:`s"
                )
            return matches[0], rest[len(name) + 1 :]
    guess = rest.split(".params.")[0].split(".remap.")[0]
    if guess == rest and "." in rest:
        guess = rest.rsplit(".", 1)[0]
    raise _OverrideFailed(f"no node named '{guess}'", closest(guess, names))


def _override_node(definition: TreeDefinition, rest: str, value: Any) -> None:
    node, what = _find_node(definition, rest)
    field_name, _, keys = what.partition(".")
    session = _session(definition)
    old = (node.params, node.config, node.remap)
    if node.kind == "behaviour":
        assert node.cls is not None
        params_cls = getattr(node.cls, "Params", None)
        if field_name == "params" and keys:
            params = _set_nested(node.params, keys.split("."), value, node.config, _fields(params_cls))
            config, _ = session._params(
                params_cls, params, f"behaviour '{node.name}' ({node.behaviour})", node.pos
            )
            _fail_from(session)
            node.params, node.config = params, config
        elif field_name == "remap" and keys:
            remap = _copy(node.remap, node.pos)
            remap[keys] = value
            holder = PosDict(node.pos)
            holder["remap"] = remap
            checked = session._remap(node.cls, holder, node.name)
            _fail_from(session)
            assert checked is not None
            node.remap = checked
        else:
            raise _OverrideFailed(
                f"set tree.{node.name}.params.<parameter> or tree.{node.name}.remap.<port>",
                closest(field_name, ("params", "remap")),
            )
    else:
        kind = NODE_KINDS[node.kind]
        options = _option_names(kind.options)
        if field_name == "params" and keys:
            field_name, _, keys = keys.partition(".")
        if keys or field_name not in options:
            raise _OverrideFailed(
                f"{node.kind} '{node.name}' has "
                + (f"options {', '.join(options)}" if options else "no options"),
                closest(field_name, options),
            )
        params = _copy(node.params, node.pos)
        params[field_name] = value
        config, _ = session._params(kind.options, params, f"{node.kind} '{node.name}'", node.pos)
        _fail_from(session)
        node.params, node.config = params, config

    def undo() -> None:
        node.params, node.config, node.remap = old

    _recheck(definition, undo)


def _fields(cls: type | None) -> list[str]:
    return _option_names(cls)


def _recheck(definition: TreeDefinition, undo: Any) -> None:
    """Check the plugin references of the whole tree; on failure, undo the override and report it."""
    from afi_bt.treefile.loader import check_definition

    errors = check_definition(definition)
    if errors:
        undo()
        raise _OverrideFailed(errors[0].message, errors[0].choices)
