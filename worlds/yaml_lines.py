"""YAML that remembers where each value came from, so errors can name a line.

`load_yaml` parses with PyYAML's safe loader (plain data only: no tags that build
Python objects, nothing is ever executed) and returns the data together with the
line of every key and value, addressed by its path (``("world", "objects", 0,
"radius")``). Two things differ from plain ``yaml.safe_load``:

- A key given twice in one mapping is an error (PyYAML silently keeps the last).
- ``1e-3`` is a float (YAML 1.1, which PyYAML follows, wants ``1.0e-3``).
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Any

import yaml

Path_ = tuple[str | int, ...]
"""Where a value sits in the document: mapping keys and list indices from the root."""

_MERGE_TAG = "tag:yaml.org,2002:merge"


class YamlError(Exception):
    """The text is not valid YAML (or has a duplicate key); ``line`` is 1-based, or None."""

    def __init__(self, message: str, line: int | None = None) -> None:
        super().__init__(message)
        self.message = message
        self.line = line


@dataclass(frozen=True)
class Lines:
    """Where one entry of the document is written (1-based lines).

    Attributes:
        key: the line of the mapping key (for a list item: the item's first line).
        value: the line where the value starts.
        scalar: whether the value is a scalar (a number, string, ...).
    """

    key: int
    value: int
    scalar: bool


@dataclass(frozen=True)
class YamlDocument:
    """Parsed data and the lines of every entry in it."""

    data: Any
    lines: dict[Path_, Lines]

    def deepest(self, path: Path_) -> Path_:
        """The longest prefix of ``path`` that exists in the document."""
        node = self.data
        for depth, part in enumerate(path):
            in_mapping = isinstance(node, dict) and part in node
            in_list = isinstance(node, list) and isinstance(part, int) and 0 <= part < len(node)
            if not (in_mapping or in_list):
                return path[:depth]
            node = node[part]
        return path

    def line_of(self, path: Path_, *, key: bool = False) -> int | None:
        """The line to blame for ``path``.

        A scalar is blamed on the line of its value (unless ``key``), anything
        else on the line of its key; a path that does not exist (a missing field)
        on the key of its deepest existing parent.
        """
        found = self.deepest(path)
        lines = self.lines.get(found)
        if lines is None:
            return None
        if found == path and lines.scalar and not key:
            return lines.value
        return lines.key


class _Loader(yaml.SafeLoader):
    """The safe loader, with exponent floats that have no decimal point."""


_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:[0-9][0-9_]*)(?:\.[0-9_]*)?[eE][-+]?[0-9]+$"),
    list("-+0123456789"),
)


def _line(node: yaml.Node) -> int:
    return node.start_mark.line + 1


def _check_duplicate_keys(node: yaml.Node, seen: set[int]) -> None:
    if id(node) in seen:  # an alias: already checked where its anchor is
        return
    seen.add(id(node))
    if isinstance(node, yaml.MappingNode):
        keys: dict[tuple[str, str], int] = {}
        for key_node, value_node in node.value:
            if isinstance(key_node, yaml.ScalarNode) and key_node.tag != _MERGE_TAG:
                ident = (key_node.tag, key_node.value)
                if ident in keys:
                    raise YamlError(
                        f"duplicate key '{key_node.value}' (first given on line {keys[ident]})",
                        _line(key_node),
                    )
                keys[ident] = _line(key_node)
            _check_duplicate_keys(key_node, seen)
            _check_duplicate_keys(value_node, seen)
    elif isinstance(node, yaml.SequenceNode):
        for item in node.value:
            _check_duplicate_keys(item, seen)


def _record_lines(
    loader: _Loader, node: yaml.Node, path: Path_, lines: dict[Path_, Lines], active: set[int]
) -> None:
    if id(node) in active:  # a recursive alias: the data has no end, stop here
        return
    active.add(id(node))
    if isinstance(node, yaml.MappingNode):
        # After construction the merge keys (<<) are flattened into node.value, in
        # the order PyYAML applies them: the last pair for a key is the one kept.
        for key_node, value_node in node.value:
            if not isinstance(key_node, yaml.ScalarNode):
                continue
            key = loader.construct_object(key_node, deep=True)
            sub = (*path, key)
            lines[sub] = Lines(_line(key_node), _line(value_node), isinstance(value_node, yaml.ScalarNode))
            _record_lines(loader, value_node, sub, lines, active)
    elif isinstance(node, yaml.SequenceNode):
        for index, item in enumerate(node.value):
            sub = (*path, index)
            lines[sub] = Lines(_line(item), _line(item), isinstance(item, yaml.ScalarNode))
            _record_lines(loader, item, sub, lines, active)
    active.discard(id(node))


def load_yaml(text: str) -> YamlDocument:
    """Parse one YAML document, keeping the line of every entry.

    Args:
        text: the YAML source.

    Returns:
        The data (None for an empty document) and its lines.

    Raises:
        YamlError: the text is not valid YAML, holds more than one document, uses a
            tag the safe loader refuses, or repeats a key within a mapping.
    """
    loader = _Loader(text)
    try:
        node = loader.get_single_node()
        if node is None:
            return YamlDocument(None, {(): Lines(1, 1, True)})
        _check_duplicate_keys(node, set())
        data = loader.construct_document(node)
        lines: dict[Path_, Lines] = {(): Lines(_line(node), _line(node), isinstance(node, yaml.ScalarNode))}
        _record_lines(loader, node, (), lines, set())
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        problem = exc.problem or exc.context or "invalid YAML"
        raise YamlError(f"YAML syntax error: {problem}", mark.line + 1 if mark else None) from exc
    except yaml.YAMLError as exc:
        raise YamlError(f"YAML error: {exc}") from exc
    finally:
        loader.dispose()
    return YamlDocument(data, lines)
