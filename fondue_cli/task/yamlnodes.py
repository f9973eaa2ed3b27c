"""YAML with positions: every value keeps the file, line and column it came from.

PyYAML's composer gives nodes with start marks; we turn them into small wrappers
(:class:`YMap`, :class:`YSeq`, :class:`YScalar`) so that later stages can point a user at
the exact place of a mistake. Two things PyYAML accepts silently are errors here:
duplicate keys, and non-string keys. Floats are read as YAML 1.2 writes them (``1e-6`` is a
number, not the string PyYAML 1.1 makes of it), and, as in YAML 1.2, ``2024-05-01`` is
text, not a date.

A file is hostile input until read: :func:`read_source` decodes it (UTF-8, or a clean
error at the byte that is not), and :func:`parse_yaml` enforces the reader's limits
(docs/task-format.md, "The reader's limits") before anything is built from it:

* at most :data:`MAX_BYTES` bytes;
* no control characters (a NUL byte anywhere, even in a comment, is reported at its place);
* lists and mappings nested at most :data:`MAX_DEPTH` deep — counted on the parser's event
  stream, before PyYAML's recursive composer could exhaust the stack;
* at most :data:`MAX_VALUES` values once aliases are expanded (an "alias bomb" of a few
  hundred bytes would otherwise expand to 10⁹ values), and no alias inside the list or
  mapping it names (``&a [*a]``);
* explicit tags only where the value fits them (``!!float abc`` is an error at its place),
  and only the tags of numbers, text, booleans and null.
"""

from __future__ import annotations

import re
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from fondue_cli.errors import Diagnostic, Diagnostics, FondueError, Mark

MAX_BYTES = 256 << 10  # a task, recipe or scene file: 256 KiB (the largest example is 9 kB)
MAX_DEPTH = 64  # lists and mappings inside each other (the examples need 6)
MAX_VALUES = 200_000  # values after alias expansion (the FondueBot recipe has 587)

_CORE = "tag:yaml.org,2002:"
_SCALAR_TAGS = {_CORE + "str": "text", _CORE + "int": "a whole number", _CORE + "float": "a number",
                _CORE + "bool": "true or false", _CORE + "null": "null"}
_TIMESTAMP = _CORE + "timestamp"


def _yaml12(loader: Any) -> None:
    """Resolve plain scalars as YAML 1.2 does: 1e-6 is a float, 2024-05-01 is text."""
    loader.yaml_implicit_resolvers = {
        first: [(tag, rx) for tag, rx in resolvers if tag != _TIMESTAMP]
        for first, resolvers in yaml.SafeLoader.yaml_implicit_resolvers.items()
    }
    loader.add_implicit_resolver(
        _CORE + "float",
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


class _Loader(yaml.SafeLoader):
    """SafeLoader reading YAML 1.2 scalars (:func:`_yaml12`); its errors are the messages."""


_yaml12(_Loader)

if getattr(yaml, "__with_libyaml__", False):
    class _FastLoader(yaml.CSafeLoader):
        """libyaml's parser with the same resolvers: ten times faster on what is valid."""

    _yaml12(_FastLoader)
    _FAST: type = _FastLoader
else:  # pragma: no cover - PyYAML without libyaml
    _FAST = _Loader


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


def _mark(file: str, node: yaml.Node | yaml.Event) -> Mark:
    m = node.start_mark
    return Mark(file, m.line + 1, m.column + 1)


def read_source(path: str | Path, what: str = "") -> str:
    """The text of a YAML file, or FondueError: missing, unreadable, too large, not UTF-8.

    ``what`` names the file in messages ("the scene"); a UTF-8 byte-order mark is skipped.
    A file in UTF-16 or UTF-32 (a byte-order mark) or with a byte that is not UTF-8 (a
    Latin-1 "é") is reported at that byte's line and column, like any other mistake.
    """
    path = Path(path)
    file = str(path)
    name = f"{what} {file}" if what else file
    try:
        with open(path, "rb") as f:
            data = f.read(MAX_BYTES + 1)
    except FileNotFoundError:
        raise FondueError([Diagnostic(f"no such file: {name}", None, "check the path")]) from None
    except IsADirectoryError:
        raise FondueError([Diagnostic(f"{name} is a directory, not a file", None,
                                      "name the YAML file in it")]) from None
    except OSError as err:
        raise FondueError([Diagnostic(f"cannot read {name}: {err.strerror or err}", None, None)]) from None
    if len(data) > MAX_BYTES:
        raise FondueError([Diagnostic(
            f"the file is larger than fondue reads ({MAX_BYTES // 1024} KiB)", Mark(file, 1, 1),
            "a task, recipe or scene file is a few kilobytes; split it, or check that this is "
            "the file you meant")])
    for bom, enc in ((b"\xff\xfe\x00\x00", "UTF-32"), (b"\x00\x00\xfe\xff", "UTF-32"),
                     (b"\xff\xfe", "UTF-16"), (b"\xfe\xff", "UTF-16")):
        if data.startswith(bom):
            raise FondueError([Diagnostic(f"the file is {enc} text; fondue reads UTF-8",
                                          Mark(file, 1, 1), "save it as UTF-8")])
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as err:
        before = data[:err.start]
        line = before.count(b"\n") + 1
        col = len(before[before.rfind(b"\n") + 1:].decode("utf-8", "replace")) + 1
        raise FondueError([Diagnostic(
            f"byte 0x{data[err.start]:02x} is not UTF-8 text", Mark(file, line, col),
            "save the file as UTF-8 (this byte is likely Latin-1 or Windows-1252)")]) from None


_NON_PRINTABLE = yaml.reader.Reader.NON_PRINTABLE
_CONTROL_NAMES = {0: "NUL", 7: "BEL", 8: "backspace", 0x1B: "ESC", 0x7F: "DEL", 0xFFFE: "a noncharacter",
                  0xFFFF: "a noncharacter"}


def _at(text: str, index: int, file: str) -> Mark:
    line = text.count("\n", 0, index) + 1
    return Mark(file, line, index - (text.rfind("\n", 0, index) + 1) + 1)


def _check_characters(text: str, file: str) -> None:
    bad = _NON_PRINTABLE.search(text)
    if bad is None:
        return
    code = ord(bad.group()[0])
    name = _CONTROL_NAMES.get(code, "a control character")
    raise FondueError([Diagnostic(
        f"the file contains {name} (U+{code:04X}), which YAML does not allow anywhere, "
        "not even in a comment", _at(text, bad.start(), file),
        "delete it; this is often the sign of a binary or damaged file")])


def _check_nesting(text: str, file: str) -> bool:
    """Walk the parser's events (not recursive) and refuse nesting deeper than MAX_DEPTH.

    Returns False when the fast parser finds the text invalid (the careful one then says
    why, with its own message). PyYAML 6.0.5 and later refuse deep flow nesting in the
    scanner itself, before the events reach this walk: that refusal is reported here too,
    at the scanner's mark (the careful parser would recurse before it got there)."""
    depth = 0
    loader = _FAST(text)
    hint = "a task file needs a few levels; check the brackets"
    too_deep = f"lists and mappings are nested deeper than fondue reads ({MAX_DEPTH} levels)"
    try:
        while loader.check_event():
            event = loader.get_event()
            if isinstance(event, (yaml.SequenceStartEvent, yaml.MappingStartEvent)):
                depth += 1
                if depth > MAX_DEPTH:
                    raise FondueError([Diagnostic(too_deep, _mark(file, event), hint)])
            elif isinstance(event, (yaml.SequenceEndEvent, yaml.MappingEndEvent)):
                depth -= 1
    except yaml.MarkedYAMLError as err:
        m = err.problem_mark
        if m is not None and "nesting depth" in (err.problem or ""):
            raise FondueError([Diagnostic(too_deep, Mark(file, m.line + 1, m.column + 1), hint)]) from None
        return False
    except yaml.YAMLError:
        return False
    finally:
        loader.dispose()
    return True


_TAG_PREFIX = re.compile(r"^tag:yaml\.org,2002:")


def _short(tag: str) -> str:
    return _TAG_PREFIX.sub("!!", tag)


class _Converter:
    """Marked YAML nodes -> YNode trees; alias expansion is counted against MAX_VALUES.

    An alias is the same node object as its anchor: it is converted once (``_done`` keeps
    each converted node with the size and height of its expansion), so that even an alias
    bomb is refused in microseconds per distinct node, while the tree the later stages walk
    is exactly what the text means.
    """

    def __init__(self, file: str, diags: Diagnostics):
        self.file = file
        self.diags = diags
        self.loader = _Loader("")
        self.values = 0  # values of the expanded tree so far
        self.path: set[int] = set()  # ids of the collections being converted (aliases into them loop)
        self._done: dict[int, tuple[YNode, int, int]] = {}  # id -> (tree, values, height)

    def scalar(self, node: yaml.Node, mark: Mark) -> tuple[bool, Any]:
        """(ok, value) of a scalar node; a tag that does not fit its value is recorded."""
        if node.tag not in _SCALAR_TAGS:
            self.diags.error(f"the tag {_short(node.tag)} is not one fondue reads", mark,
                             "remove it: fondue files hold numbers, text, true/false and null")
            return False, None
        try:
            return True, self.loader.construct_object(node)
        except Exception:
            what = _SCALAR_TAGS[node.tag]
            text = node.value if len(node.value) <= 40 else node.value[:37] + "..."
            self.diags.error(f"{text!r} cannot be read as {what} ({_short(node.tag)})", mark,
                             f"write {what}, or remove the tag")
            return False, None

    def convert(self, node: yaml.Node, depth: int = 1) -> YNode:
        return self._convert(node, depth)[0]

    def _count(self, values: int, height: int, depth: int, mark: Mark) -> None:
        self.values += values
        if self.values > MAX_VALUES:
            raise FondueError([Diagnostic(
                f"the file holds more than {MAX_VALUES} values once its aliases are expanded", mark,
                "an alias (*name) copies what its anchor (&name) names; aliases of aliases "
                "multiply, so write the values out instead")])
        if depth + height - 1 > MAX_DEPTH:  # aliases of nested values nest deeper than the text
            raise FondueError([Diagnostic(
                f"lists and mappings are nested deeper than fondue reads ({MAX_DEPTH} levels) "
                "once aliases are expanded", mark, "write the values out instead of aliasing them")])

    def _convert(self, node: yaml.Node, depth: int) -> tuple[YNode, int, int]:
        """(tree, values in it, height) of ``node`` placed at ``depth``."""
        mark = _mark(self.file, node)
        done = self._done.get(id(node))
        if done is not None:  # an alias of a node converted before
            self._count(done[1], done[2], depth, mark)
            return done
        if isinstance(node, yaml.ScalarNode):
            self._count(1, 0, depth, mark)
            out: tuple[YNode, int, int] = (YScalar(mark, self.scalar(node, mark)[1]), 1, 0)
        else:
            if id(node) in self.path:
                raise FondueError([Diagnostic(
                    "this alias refers to a list or mapping that contains it, which never ends", mark,
                    "an alias (*name) must name a value written before it, outside it")])
            self._count(1, 1, depth, mark)
            self.path.add(id(node))
            try:
                children = [(k, self._convert(n, depth + 1)) for k, n in self._items(node)]
            finally:
                self.path.discard(id(node))
            values = 1 + sum(c[1] for _, c in children)
            height = 1 + max((c[2] for _, c in children), default=0)
            if isinstance(node, yaml.SequenceNode):
                tree: YNode = YSeq(mark, [c[0] for _, c in children])
            else:
                tree = YMap(mark, {k[0]: c[0] for k, c in children}, {k[0]: k[1] for k, _ in children})
            out = (tree, values, height)
        self._done[id(node)] = out
        return out

    def _items(self, node: yaml.Node) -> list[tuple[Any, yaml.Node]]:
        """A list's items (key None), or a mapping's (key, mark) and values: the keys checked."""
        if isinstance(node, yaml.SequenceNode):
            return [(None, n) for n in node.value]
        diags = self.diags
        seen: dict[str, Mark] = {}
        out = []
        for key_node, value_node in node.value:
            kmark = _mark(self.file, key_node)
            if not isinstance(key_node, yaml.ScalarNode):
                diags.error("a key must be a plain word, not a list or mapping", kmark)
                continue
            ok, key = self.scalar(key_node, kmark)
            if not ok:
                continue
            if key is None:
                diags.error(f"{key!r} is not a valid key", kmark)
                continue
            key = str(key)
            if key in seen:
                diags.error(
                    f"duplicate key '{key}' (first given at line {seen[key].line})",
                    kmark,
                    "give each key once; YAML would silently keep only the last",
                )
                continue
            seen[key] = kmark
            out.append(((key, kmark), value_node))
        return out


def _compose(text: str, file: str, loader_class: type) -> yaml.Node | None:
    loader = loader_class(text)
    try:
        return loader.get_single_node()
    except yaml.MarkedYAMLError as err:
        m = err.problem_mark or err.context_mark
        mark = Mark(file, m.line + 1, m.column + 1) if m else None
        problem = err.problem or str(err)
        context = f" ({err.context})" if err.context else ""
        raise FondueError([Diagnostic(f"this is not valid YAML: {problem}{context}", mark,
                                      "check indentation, colons and brackets near this place")]) from None
    except yaml.YAMLError as err:
        raise FondueError([Diagnostic(f"this is not valid YAML: {err}", None, None, file)]) from None
    except RecursionError:  # only if the event walk and the composer disagree on the text
        raise FondueError([Diagnostic(f"lists and mappings are nested deeper than fondue reads "
                                      f"({MAX_DEPTH} levels)", None, None, file)]) from None
    finally:
        loader.dispose()


def parse_yaml(text: str, file: str) -> YNode:
    """Parse one YAML document into marked nodes, or raise FondueError with positions."""
    if len(text) > MAX_BYTES:
        raise FondueError([Diagnostic(f"the text is larger than fondue reads ({MAX_BYTES // 1024} KiB)",
                                      Mark(file, 1, 1), "split it")])
    _check_characters(text, file)
    node = None
    if _check_nesting(text, file):
        try:
            node = _compose(text, file, _FAST)
        except FondueError:
            node = None
    if node is None:  # invalid or empty: the pure-Python parser says where and why
        node = _compose(text, file, _Loader)
    if node is None:
        raise FondueError([Diagnostic("the file is empty", Mark(file, 1, 1),
                                      "a task file starts with `fondue: 1`")])
    diags = Diagnostics(file)
    root = _Converter(file, diags).convert(node)
    diags.raise_if_any()
    return root
