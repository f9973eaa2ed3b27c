"""YAML with positions: every value keeps the file, line and column it came from.

PyYAML's composer gives nodes with start marks; we turn them into small wrappers
(:class:`YMap`, :class:`YSeq`, :class:`YScalar`) so that later stages can point a user at
the exact place of a mistake. Two things PyYAML accepts silently are errors here:
duplicate keys, and non-string keys. Floats are read as YAML 1.2 writes them (``1e-6`` is a
number, not the string PyYAML 1.1 makes of it).
"""

from __future__ import annotations

import re
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Any

import yaml

from fondue_cli.errors import Diagnostic, Diagnostics, FondueError, Mark


class _Loader(yaml.SafeLoader):
    """SafeLoader that also resolves YAML 1.2 floats such as 1e-6 and -2E3."""


_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(
        r"""^(?:[-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+]?[0-9]+)?
        |[-+]?(?:[0-9][0-9_]*)(?:[eE][-+]?[0-9]+)
        |\.[0-9_]+(?:[eE][-+][0-9]+)?
        |[-+]?\.(?:inf|Inf|INF)
        |\.(?:nan|NaN|NAN))$""",
        re.X,
    ),
    list("-+0123456789."),
)


@dataclass
class YNode:
    mark: Mark

    def describe(self) -> str:
        raise NotImplementedError


@dataclass
class YScalar(YNode):
    value: Any  # str, int, float, bool or None

    def describe(self) -> str:
        v = self.value
        if v is None:
            return "nothing (null)"
        if isinstance(v, bool):
            return f"the boolean {str(v).lower()}"
        if isinstance(v, (int, float)):
            return f"the number {v!r}"
        return f"the text {v!r}"


@dataclass
class YSeq(YNode):
    items: list[YNode] = field(default_factory=list)

    def describe(self) -> str:
        return f"a list of {len(self.items)} item{'s' if len(self.items) != 1 else ''}"

    def __iter__(self) -> Iterator[YNode]:
        return iter(self.items)

    def __len__(self) -> int:
        return len(self.items)


@dataclass
class YMap(YNode):
    entries: dict[str, YNode] = field(default_factory=dict)
    key_marks: dict[str, Mark] = field(default_factory=dict)

    def describe(self) -> str:
        return "a mapping" + (f" with keys {', '.join(self.entries)}" if self.entries else " (empty)")

    def get(self, key: str) -> YNode | None:
        return self.entries.get(key)

    def __contains__(self, key: str) -> bool:
        return key in self.entries

    def keys(self) -> list[str]:
        return list(self.entries)

    def key_mark(self, key: str) -> Mark:
        return self.key_marks.get(key, self.mark)


def _mark(file: str, node: yaml.Node) -> Mark:
    m = node.start_mark
    return Mark(file, m.line + 1, m.column + 1)


def _convert(node: yaml.Node, file: str, loader: _Loader, diags: Diagnostics) -> YNode:
    mark = _mark(file, node)
    if isinstance(node, yaml.MappingNode):
        out = YMap(mark)
        for key_node, value_node in node.value:
            kmark = _mark(file, key_node)
            if not isinstance(key_node, yaml.ScalarNode):
                diags.error("a key must be a plain word, not a list or mapping", kmark)
                continue
            key = loader.construct_object(key_node)
            if key is None or isinstance(key, (list, dict)):
                diags.error(f"{key!r} is not a valid key", kmark)
                continue
            key = str(key)
            if key in out.entries:
                first = out.key_marks[key]
                diags.error(
                    f"duplicate key '{key}' (first given at line {first.line})",
                    kmark,
                    "give each key once; YAML would silently keep only the last",
                )
                continue
            out.entries[key] = _convert(value_node, file, loader, diags)
            out.key_marks[key] = kmark
        return out
    if isinstance(node, yaml.SequenceNode):
        return YSeq(mark, [_convert(n, file, loader, diags) for n in node.value])
    try:
        value = loader.construct_object(node)
    except yaml.YAMLError as err:
        diags.error(f"cannot read this value: {err}", mark)
        value = None
    return YScalar(mark, value)


def parse_yaml(text: str, file: str) -> YNode:
    """Parse one YAML document into marked nodes, or raise FondueError with positions."""
    loader = _Loader(text)
    try:
        node = loader.get_single_node()
    except yaml.MarkedYAMLError as err:
        m = err.problem_mark or err.context_mark
        mark = Mark(file, m.line + 1, m.column + 1) if m else None
        problem = err.problem or str(err)
        context = f" ({err.context})" if err.context else ""
        raise FondueError([Diagnostic(f"this is not valid YAML: {problem}{context}", mark,
                                      "check indentation, colons and brackets near this place")]) from None
    except yaml.YAMLError as err:
        raise FondueError([Diagnostic(f"this is not valid YAML: {err}", None, None, file)]) from None
    finally:
        loader.dispose()
    if node is None:
        raise FondueError([Diagnostic("the file is empty", Mark(file, 1, 1),
                                      "a task file starts with `fondue: 1`")])
    diags = Diagnostics(file)
    root = _convert(node, file, _Loader(""), diags)
    diags.raise_if_any()
    return root
