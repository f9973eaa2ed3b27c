"""Mutants of fondue's input files: what a new user's editor, a copy or a disk can make of them.

Each operator takes the file's bytes and a seeded :class:`random.Random` and returns the
mutated bytes and a short description (what was done, where). The operators:

* keys: a line deleted, a key renamed (a typo, another known key), a line duplicated
  (a duplicate key), a line's indentation changed;
* values: a scalar swapped for another type (text, list, mapping, null, boolean), a number
  made extreme (1e308, 1e-320, -0.0, NaN, inf, 10**400, ...), a tag added (``!!float``,
  ``!!timestamp``, ``!!binary``, ``!!python/object``, ``!foo`` ...), an alias (undefined,
  self-referencing, a bomb), deep nesting;
* recipes: a condition or quantity swapped for a hostile expression;
* bytes: UTF-16 / Latin-1 / a byte-order mark / CRLF, a NUL or control character, the file
  cut at a random byte, random bytes overwritten, a binary file.

Everything is deterministic given the seed: the same mutants in CI and on a laptop.
"""

from __future__ import annotations

import random
import re
from collections.abc import Callable
from dataclasses import dataclass

Mutation = tuple[bytes, str]

KEY_LINE = re.compile(rb"^(\s*-?\s*)([A-Za-z_][A-Za-z0-9_.]*)(\s*:)(.*)$")
NUMBER = re.compile(rb"(?<![\w.])-?\d+(?:\.\d*)?(?:[eE][-+]?\d+)?(?![\w.])")
SCALAR_VALUE = re.compile(rb"(:\s+)([^\s\[{#][^#\n]*?)(\s*(?:#.*)?)$")

EXTREME = [b"1e308", b"-1e308", b"1e-320", b"-0.0", b"0", b"-1", b".nan", b".inf", b"-.inf",
           b"18446744073709551616", b"1" + b"0" * 400, b"1e9", b"123456789012345678901234567890",
           b"0.000000001", b"1e999", b"-9223372036854775809"]
SWAPS = [b"abc", b"[1, 2]", b"{a: 1}", b"null", b"true", b"''", b"[]", b"{}", b"[[[]]]",
         b"[.nan, .nan, .nan]", b"[1e308, 1e308, 1e308]", b"'0.5'", b"here", b"home", b"free"]
TAGS = [b"!!float", b"!!int", b"!!str", b"!!bool", b"!!null", b"!!binary", b"!!timestamp",
        b"!!python/object:os.system", b"!!python/name:os.system", b"!foo", b"!!set", b"!!map",
        b"!!seq", b"!!omap", b"!<tag:yaml.org,2002:float>"]
EXPRESSIONS = [b"10 ** 10 ** 8 >= 73", b"pot_temperature / 0 > 1", b"(0 - 1) ** 0.5 > 0",
               b"-" * 5000 + b"1 > 0", b"__import__('os').system('true') > 0", b"pot_temperature.real > 1",
               b"1 if pot_temperature else 2", b"[1][0] > 0", b"pot_temperature >", b"1e999 > 1",
               b"pot_temperature ** pot_temperature ** pot_temperature > 1", b"not not not 1",
               b"(" * 300 + b"1" + b")" * 300 + b" > 0", b"70 * persons / (persons - persons)",
               b"caquelon.wine_ml.x >= 1", b"'73' >= 73", b"pot_temperature >= 73 and", b"lambda: 1"]
CONTROL = [b"\x00", b"\x07", b"\x1b", b"\x7f", b"\xef\xbf\xbe", b"\x0c", b"\x08"]


def _lines(data: bytes) -> list[bytes]:
    return data.split(b"\n")


def _content_lines(lines: list[bytes]) -> list[int]:
    return [i for i, ln in enumerate(lines) if ln.strip() and not ln.lstrip().startswith(b"#")]


def _pick(rng: random.Random, seq):
    return seq[rng.randrange(len(seq))]


def delete_line(data: bytes, rng: random.Random) -> Mutation:
    lines = _lines(data)
    i = _pick(rng, _content_lines(lines))
    return b"\n".join(lines[:i] + lines[i + 1:]), f"deleted line {i + 1}"


def duplicate_line(data: bytes, rng: random.Random) -> Mutation:
    lines = _lines(data)
    i = _pick(rng, _content_lines(lines))
    return b"\n".join(lines[:i + 1] + lines[i:]), f"duplicated line {i + 1}"


def reindent(data: bytes, rng: random.Random) -> Mutation:
    lines = _lines(data)
    i = _pick(rng, _content_lines(lines))
    d = _pick(rng, [-4, -2, -1, 1, 2, 3, 8])
    ln = lines[i]
    if d > 0:
        lines[i] = b" " * d + ln
    else:
        lines[i] = ln[min(-d, len(ln) - len(ln.lstrip(b" "))):]
    return b"\n".join(lines), f"indent {d:+d} at line {i + 1}"


def rename_key(data: bytes, rng: random.Random) -> Mutation:
    lines = _lines(data)
    keyed = [i for i in _content_lines(lines) if KEY_LINE.match(lines[i])]
    if not keyed:
        return delete_line(data, rng)
    i = _pick(rng, keyed)
    m = KEY_LINE.match(lines[i])
    key = m.group(2)
    others = sorted({KEY_LINE.match(lines[j]).group(2) for j in keyed} - {key})
    choice = rng.randrange(4)
    if choice == 0 and len(key) > 1:  # a typo: drop a letter
        k = rng.randrange(len(key))
        new = key[:k] + key[k + 1:]
    elif choice == 1 and len(key) > 1:  # swap two letters
        k = rng.randrange(len(key) - 1)
        new = key[:k] + key[k + 1:k + 2] + key[k:k + 1] + key[k + 2:]
    elif choice == 2 and others:  # another key of the file
        new = _pick(rng, others)
    else:
        new = key.upper()
    lines[i] = m.group(1) + new + m.group(3) + m.group(4)
    return b"\n".join(lines), f"key '{key.decode()}' -> '{new.decode()}' at line {i + 1}"


def _value_lines(lines: list[bytes]) -> list[int]:
    return [i for i in _content_lines(lines) if SCALAR_VALUE.search(lines[i])]


def swap_type(data: bytes, rng: random.Random) -> Mutation:
    lines = _lines(data)
    cands = _value_lines(lines)
    if not cands:
        return delete_line(data, rng)
    i = _pick(rng, cands)
    new = _pick(rng, SWAPS)
    lines[i] = SCALAR_VALUE.sub(lambda m: m.group(1) + new + m.group(3), lines[i], count=1)
    return b"\n".join(lines), f"value at line {i + 1} -> {new.decode()}"


def extreme_number(data: bytes, rng: random.Random) -> Mutation:
    spots = [m for m in NUMBER.finditer(data) if not _in_comment(data, m.start())]
    if not spots:
        return swap_type(data, rng)
    m = _pick(rng, spots)
    new = _pick(rng, EXTREME)
    what = f"number {m.group().decode()} at byte {m.start()} -> {new[:24].decode()}"
    return data[:m.start()] + new + data[m.end():], what


def _in_comment(data: bytes, at: int) -> bool:
    start = data.rfind(b"\n", 0, at) + 1
    return b"#" in data[start:at]


def add_tag(data: bytes, rng: random.Random) -> Mutation:
    lines = _lines(data)
    cands = _value_lines(lines) or _content_lines(lines)
    i = _pick(rng, cands)
    tag = _pick(rng, TAGS)
    if rng.random() < 0.25 and KEY_LINE.match(lines[i]):  # on the key
        m = KEY_LINE.match(lines[i])
        lines[i] = m.group(1) + tag + b" " + m.group(2) + m.group(3) + m.group(4)
        return b"\n".join(lines), f"tag {tag.decode()} on the key at line {i + 1}"
    lines[i] = SCALAR_VALUE.sub(lambda m: m.group(1) + tag + b" " + m.group(2) + m.group(3), lines[i], count=1)
    return b"\n".join(lines), f"tag {tag.decode()} on the value at line {i + 1}"


def alias(data: bytes, rng: random.Random) -> Mutation:
    kind = rng.randrange(4)
    if kind == 0:  # an alias bomb at the top
        levels = rng.randrange(5, 10)
        bomb = b"b0: &b0 [0, 0, 0, 0, 0, 0, 0, 0, 0, 0]\n" + b"".join(
            b"b%d: &b%d [" % (i, i) + b", ".join([b"*b%d" % (i - 1)] * 10) + b"]\n" for i in range(1, levels))
        return bomb + data, f"alias bomb of 10^{levels} values"
    lines = _lines(data)
    cands = _value_lines(lines)
    if not cands:
        return delete_line(data, rng)
    i = _pick(rng, cands)
    new = [b"*nowhere", b"&a [*a]", b"&a {x: *a}", b"&a [1, [2, *a]]"][kind - 1] if kind < 4 else b"*nowhere"
    lines[i] = SCALAR_VALUE.sub(lambda m: m.group(1) + new + m.group(3), lines[i], count=1)
    return b"\n".join(lines), f"alias {new.decode()} at line {i + 1}"


def nest(data: bytes, rng: random.Random) -> Mutation:
    lines = _lines(data)
    cands = _value_lines(lines)
    if not cands:
        return delete_line(data, rng)
    i = _pick(rng, cands)
    depth = _pick(rng, [8, 70, 500, 5000])
    if rng.random() < 0.5:
        new = b"[" * depth + b"1" + b"]" * depth
    else:
        new = b"{a: " * depth + b"1" + b"}" * depth
    lines[i] = SCALAR_VALUE.sub(lambda m: m.group(1) + new + m.group(3), lines[i], count=1)
    return b"\n".join(lines), f"value at line {i + 1} nested {depth} deep"


def expression(data: bytes, rng: random.Random) -> Mutation:
    spots = list(re.finditer(rb'(until|check): "([^"]*)"', data))
    spots += list(re.finditer(rb"(wine_ml|cheese_g): ([^,}\n]+)", data))
    if not spots:
        return swap_type(data, rng)
    m = _pick(rng, spots)
    new = _pick(rng, EXPRESSIONS)
    quoted = b'"' + new.replace(b'"', b"'") + b'"'
    if m.group(0).endswith(b'"'):
        return data[:m.start(2) - 1] + quoted + data[m.end(2) + 1:], f"{m.group(1).decode()} -> {new[:40].decode()}"
    return data[:m.start(2)] + quoted + data[m.end(2):], f"{m.group(1).decode()} -> {new[:40].decode()}"


def encoding(data: bytes, rng: random.Random) -> Mutation:
    kind = rng.randrange(6)
    text = data.decode("utf-8")
    if kind == 0:
        return text.encode("utf-16"), "encoded as UTF-16"
    if kind == 1:
        return text.encode("utf-32"), "encoded as UTF-32"
    if kind == 2:
        return b"# caf\xe9 au lait\n" + data, "a Latin-1 comment"
    if kind == 3:
        return b"\xef\xbb\xbf" + data, "a UTF-8 byte-order mark"
    if kind == 4:
        return data.replace(b"\n", b"\r\n"), "CRLF line ends"
    at = rng.randrange(len(data))
    return data[:at] + b"\xff\xfe" + data[at:], f"bytes ff fe at byte {at}"


def control(data: bytes, rng: random.Random) -> Mutation:
    at = rng.randrange(len(data))
    c = _pick(rng, CONTROL)
    return data[:at] + c + data[at:], f"control character {c!r} at byte {at}"


def truncate(data: bytes, rng: random.Random) -> Mutation:
    at = rng.randrange(len(data))
    return data[:at], f"cut at byte {at} of {len(data)}"


def garbage(data: bytes, rng: random.Random) -> Mutation:
    if rng.random() < 0.2:
        return bytes(rng.randrange(256) for _ in range(rng.randrange(1, 400))), "a binary file"
    b = bytearray(data)
    n = rng.randrange(1, 8)
    for _ in range(n):
        b[rng.randrange(len(b))] = rng.randrange(256)
    return bytes(b), f"{n} random bytes overwritten"


TEXT_OPERATORS: dict[str, Callable[[bytes, random.Random], Mutation]] = {
    "delete": delete_line, "rename": rename_key, "duplicate": duplicate_line, "indent": reindent,
    "swap": swap_type, "extreme": extreme_number, "tag": add_tag, "alias": alias, "nest": nest,
    "encoding": encoding, "control": control, "truncate": truncate, "garbage": garbage,
}
#: How often each operator is drawn: the value mutations, where most defects were, more.
WEIGHTS = {"delete": 2, "rename": 2, "duplicate": 1, "indent": 1, "swap": 3, "extreme": 4, "tag": 2,
           "alias": 2, "nest": 1, "encoding": 1, "control": 1, "truncate": 1, "garbage": 1}
RECIPE_OPERATORS = {**TEXT_OPERATORS, "expression": expression}
RECIPE_WEIGHTS = {**WEIGHTS, "expression": 4}


@dataclass(frozen=True)
class Mutant:
    """One mutated file: which file it came from, the operator(s), what they did, the bytes."""

    source: str
    operators: tuple[str, ...]
    what: str
    data: bytes

    @property
    def label(self) -> str:
        return f"{self.source} [{'+'.join(self.operators)}] {self.what}"


def mutants(source: str, data: bytes, n: int, seed: int, recipe: bool = False) -> list[Mutant]:
    """``n`` mutants of ``data``: one operator each, a second one for every fourth."""
    ops = RECIPE_OPERATORS if recipe else TEXT_OPERATORS
    weights = RECIPE_WEIGHTS if recipe else WEIGHTS
    names = sorted(ops)
    rng = random.Random(f"{seed}:{source}")
    out = []
    for k in range(n):
        chosen = rng.choices(names, [weights[x] for x in names], k=2 if k % 4 == 3 else 1)
        b, whats = data, []
        for name in chosen:
            if not b:
                break
            try:
                b, what = ops[name](b, rng)
            except UnicodeDecodeError:  # an encoding mutation of a mutant that is not text any more
                what = "(not text: left as it is)"
            except (ValueError, IndexError):  # a second operator on a mutant with no line left for it
                what = f"({name}: nothing left to mutate)"
            whats.append(what)
        out.append(Mutant(source, tuple(chosen), "; ".join(whats), b))
    return out
