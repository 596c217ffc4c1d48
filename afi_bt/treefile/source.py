"""Safe YAML with source positions: mappings and lists that remember where each key and item was written."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import yaml
from yaml.nodes import MappingNode, Node, ScalarNode, SequenceNode

from afi_bt.treefile.errors import SourcePos, TreeError, TreeFileError

_MAP_TAG = "tag:yaml.org,2002:map"
_SEQ_TAG = "tag:yaml.org,2002:seq"
#: Deeper nesting than this is certainly a mistake (or a recursive alias).
_MAX_DEPTH = 64


class PosDict(dict[str, Any]):
    """A YAML mapping (a plain dict) that also knows where it, each key and each value were written.

    Attributes:
        pos: where the mapping starts.
        key_pos: key -> where the key is written.
        value_pos: key -> where the value starts.
    """

    def __init__(self, pos: SourcePos) -> None:
        super().__init__()
        self.pos = pos
        self.key_pos: dict[str, SourcePos] = {}
        self.value_pos: dict[str, SourcePos] = {}

    def pos_of_key(self, key: str) -> SourcePos:
        return self.key_pos.get(key, self.pos)

    def pos_of_value(self, key: str) -> SourcePos:
        return self.value_pos.get(key, self.pos)


class PosList(list[Any]):
    """A YAML sequence (a plain list) that also knows where it and each item were written.

    Attributes:
        pos: where the sequence starts.
        item_pos: where each item starts, index-aligned with the list.
    """

    def __init__(self, pos: SourcePos) -> None:
        super().__init__()
        self.pos = pos
        self.item_pos: list[SourcePos] = []

    def pos_of_item(self, index: int) -> SourcePos:
        return self.item_pos[index] if 0 <= index < len(self.item_pos) else self.pos


def pos_of(value: Any, default: SourcePos) -> SourcePos:
    """The position of a PosDict/PosList value, else `default`."""
    return value.pos if isinstance(value, PosDict | PosList) else default


def display_path(path: Path) -> str:
    """`path` relative to the working directory when it lies below it, else absolute."""
    try:
        rel = os.path.relpath(path)
    except ValueError:  # another drive on Windows
        return str(path)
    return str(path) if rel.startswith("..") else rel


# libyaml parses about ten times faster than the pure-Python parser and reports the same marks.
_SafeBase: type[yaml.SafeLoader] = getattr(yaml, "CSafeLoader", yaml.SafeLoader)


class _Loader(_SafeBase):
    """The safe loader (no Python object tags); only its scalar resolution and merge keys are used."""


def _mark_pos(file: str, mark: Any) -> SourcePos:
    return SourcePos(file, mark.line + 1, mark.column + 1) if mark is not None else SourcePos(file)


class _Converter:
    """Turns a composed YAML node graph into PosDict / PosList / scalars, collecting errors."""

    def __init__(self, file: str, loader: _Loader) -> None:
        self.file = file
        self.loader = loader
        self.errors: list[TreeError] = []

    def pos(self, node: Node) -> SourcePos:
        return _mark_pos(self.file, node.start_mark)

    def convert(self, node: Node, depth: int = 0) -> Any:
        if depth > _MAX_DEPTH:
            self.errors.append(TreeError.at(self.pos(node), None, f"nesting deeper than {_MAX_DEPTH} levels"))
            return None
        if isinstance(node, MappingNode):
            return self._mapping(node, depth)
        if isinstance(node, SequenceNode):
            if node.tag != _SEQ_TAG:
                self.errors.append(
                    TreeError.at(
                        self.pos(node),
                        None,
                        f"YAML tag '{node.tag}' is not allowed: tree files hold plain data",
                    )
                )
            out = PosList(self.pos(node))
            for item in node.value:
                out.append(self.convert(item, depth + 1))
                out.item_pos.append(self.pos(item))
            return out
        assert isinstance(node, ScalarNode)
        try:
            return self.loader.construct_object(node, deep=True)
        except yaml.YAMLError as exc:
            # Tags like !!python/object are refused by the safe constructor.
            problem = getattr(exc, "problem", None) or str(exc)
            self.errors.append(TreeError.at(self.pos(node), None, f"cannot read this value: {problem}"))
            return None

    def _mapping(self, node: MappingNode, depth: int) -> PosDict:
        if node.tag != _MAP_TAG:
            self.errors.append(
                TreeError.at(
                    self.pos(node), None, f"YAML tag '{node.tag}' is not allowed: tree files hold plain data"
                )
            )
        explicit = sum(1 for k, _ in node.value if k.tag != "tag:yaml.org,2002:merge")
        try:
            self.loader.flatten_mapping(node)  # resolves YAML merge keys (<<: *anchor), merged pairs first
        except yaml.YAMLError as exc:
            problem = getattr(exc, "problem", None) or str(exc)
            self.errors.append(TreeError.at(self.pos(node), "<<", f"bad merge key: {problem}"))
        num_merged = len(node.value) - explicit
        out = PosDict(self.pos(node))
        written: set[str] = set()  # keys written explicitly in this mapping (they may override merged ones)
        for index, (key_node, value_node) in enumerate(node.value):
            key_pos = self.pos(key_node)
            if not isinstance(key_node, ScalarNode):
                self.errors.append(
                    TreeError.at(key_pos, None, "a mapping key must be a plain word, not a collection")
                )
                continue
            raw_key = self.convert(key_node, depth + 1)
            key = raw_key if isinstance(raw_key, str) else str(raw_key)
            if index >= num_merged and key in written:
                first = out.key_pos[key]
                self.errors.append(
                    TreeError.at(key_pos, key, f"duplicate key '{key}' (first given at line {first.line})")
                )
                continue
            if index >= num_merged:
                written.add(key)
            out[key] = self.convert(value_node, depth + 1)
            out.key_pos[key] = key_pos
            out.value_pos[key] = self.pos(value_node)
        return out


def load_yaml(path: Path, text: str | None = None) -> Any:
    """Parse one YAML document safely, keeping positions; raises TreeFileError with the offending mark.

    Duplicate keys, Python object tags and several documents in one file are errors.
    """
    file = display_path(path)
    if text is None:
        try:
            text = path.read_text(encoding="utf-8")
        except OSError as exc:
            raise TreeFileError(
                [TreeError(file, 0, 0, None, f"cannot read tree file: {exc.strerror or exc}")]
            ) from exc
        except UnicodeDecodeError as exc:
            raise TreeFileError(
                [TreeError(file, 0, 0, None, f"not a UTF-8 text file: {exc.reason}")]
            ) from exc
    loader = _Loader(text)
    try:
        node = loader.get_single_node()
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        message = exc.problem or str(exc)
        if exc.context and exc.problem:
            message = f"{exc.problem} ({exc.context})"
        raise TreeFileError(
            [TreeError.at(_mark_pos(file, mark), None, f"malformed YAML: {message}")]
        ) from exc
    except yaml.YAMLError as exc:
        raise TreeFileError([TreeError(file, 0, 0, None, f"malformed YAML: {exc}")]) from exc
    finally:
        loader.dispose()
    if node is None:
        raise TreeFileError(
            [TreeError(file, 1, 1, None, "the file is empty; a tree file starts with `afi_tree: 1`")]
        )
    converter = _Converter(file, loader)
    data = converter.convert(node)
    if converter.errors:
        raise TreeFileError(converter.errors)
    return data
