"""Small arithmetic and comparison expressions of recipes: ``pot_temperature >= 73``,
``70 * persons``, ``caquelon.wine_ml >= 0.9 * 70 * persons and elapsed_s < 600``.

Parsed once, at load time, with Python's own parser and a whitelist of node types (numbers,
names, dotted names, + - * / ** and unary minus, comparisons, and / or / not, parentheses),
so a typo is reported at its file:line:column before anything moves; evaluated at run time
against a mapping of names to numbers. Nothing else — no calls, no attributes of Python
objects — can be expressed.

Evaluation is bounded: at most :data:`MAX_LENGTH` characters and :data:`MAX_DEPTH` levels
of operations, and all arithmetic is in floats (``10 ** 10 ** 8`` is an overflow, not a
bignum that takes forever). Division by zero, an overflow and a negative number to a
fractional power (a complex result) are :class:`~fondue_cli.exceptions.ExpressionError` s
naming the operation and its column; the parts made of numbers only are evaluated at load
time, so that ``validate`` reports them before the recipe runs.
"""

from __future__ import annotations

import ast
import math
import operator
from dataclasses import dataclass
from typing import cast

from fondue_cli.errors import Mark
from fondue_cli.exceptions import ExpressionError

MAX_LENGTH = 1000  # characters of one expression
MAX_DEPTH = 50  # nested operations (the FondueBot's longest condition has 5)

_BIN_SYMBOL = {ast.Add: "+", ast.Sub: "-", ast.Mult: "*", ast.Div: "/", ast.Pow: "**"}
_CMP = {ast.Lt: operator.lt, ast.LtE: operator.le, ast.Gt: operator.gt, ast.GtE: operator.ge,
        ast.Eq: operator.eq, ast.NotEq: operator.ne}


def _num(v: float) -> str:
    return f"({v:g})" if v < 0 else f"{v:g}"


def _arith(op: type[ast.operator], a: float, b: float, col: int) -> float:
    """``a op b`` in floats; ExpressionError (at ``col``) when it has no finite real value."""
    sym = _BIN_SYMBOL[op]
    try:
        if op is ast.Add:
            v = a + b
        elif op is ast.Sub:
            v = a - b
        elif op is ast.Mult:
            v = a * b
        elif op is ast.Div:
            if b == 0:
                raise ExpressionError(f"division by zero ({_num(a)} / 0)", col)
            v = a / b
        else:
            if a < 0 and b != math.floor(b):
                raise ExpressionError(f"a negative number to a fractional power has no real value "
                                      f"({_num(a)} ** {_num(b)})", col)
            if a == 0 and b < 0:
                raise ExpressionError(f"division by zero (0 ** {_num(b)})", col)
            v = math.pow(a, b)
    except OverflowError:
        raise ExpressionError(f"overflow: {_num(a)} {sym} {_num(b)} is beyond any number", col) from None
    if math.isinf(v) and math.isfinite(a) and math.isfinite(b):
        raise ExpressionError(f"overflow: {_num(a)} {sym} {_num(b)} is beyond any number", col)
    return v


@dataclass(frozen=True)
class Expression:
    """A parsed expression: its text, the names it reads, and whether it is a condition.

    ``mark`` is where the file gives it (for messages at run time), when it has a file.
    """

    text: str
    tree: ast.expr
    names: frozenset[str]
    is_condition: bool
    mark: Mark | None = None

    def evaluate(self, env: dict[str, float]) -> float | bool:
        """The value with the names of ``env`` (KeyError names a missing one); an
        ExpressionError when an operation has no finite real value (division by zero,
        overflow, a complex result) that names the expression and its line."""
        try:
            return _eval(self.tree, env)
        except ExpressionError as err:
            where = f" (line {self.mark.line})" if self.mark is not None else ""
            raise ExpressionError(f"'{self.text}'{where} cannot be evaluated: {err}", err.column) from None

    def sides(self, env: dict[str, float]) -> tuple[float, float] | None:
        """For a single ordering ``a < b``, ``a <= b``, ``a > b`` or ``a >= b``: the values
        (a, b) with ``env`` (how far the condition is from holding, e.g. a wait's progress
        bar); None for any other condition (and / or / not, ==, chains) or a side without a
        value now."""
        tree = self.tree
        if not (isinstance(tree, ast.Compare) and len(tree.ops) == 1
                and isinstance(tree.ops[0], (ast.Lt, ast.LtE, ast.Gt, ast.GtE))):
            return None
        try:
            return float(_eval(tree.left, env)), float(_eval(tree.comparators[0], env))
        except (ExpressionError, KeyError):
            return None

    def __str__(self) -> str:
        return self.text


def parse(text: str | float, want: str = "any") -> Expression:
    """Parse ``text``; ``want`` is ``"number"``, ``"condition"`` or ``"any"``."""
    if isinstance(text, bool):
        raise ExpressionError("a boolean is not an expression")
    src = str(text)
    if len(src) > MAX_LENGTH:
        raise ExpressionError(f"the expression is {len(src)} characters long; fondue reads at most "
                              f"{MAX_LENGTH}")
    try:
        tree = ast.parse(src, mode="eval").body
    except SyntaxError as err:
        raise ExpressionError(f"cannot read '{src}': {err.msg}", (err.offset or 1)) from None
    except (RecursionError, MemoryError):
        raise ExpressionError(f"the expression nests deeper than fondue reads ({MAX_DEPTH} levels)") from None
    _check_depth(tree)
    names: set[str] = set()
    cond = _check(tree, names)
    if want == "number" and cond:
        raise ExpressionError(f"'{src}' is a condition where a number is expected")
    if want == "condition" and not cond:
        raise ExpressionError(f"'{src}' is a number where a condition (e.g. 'x >= 73') is expected")
    _fold(tree)
    return Expression(src, tree, frozenset(names), cond)


def _check_depth(tree: ast.expr) -> None:
    """Refuse trees deeper than MAX_DEPTH (walked without recursion)."""
    stack: list[tuple[ast.AST, int]] = [(tree, 1)]
    while stack:
        node, depth = stack.pop()
        if depth > MAX_DEPTH:
            raise ExpressionError(f"the expression nests deeper than fondue reads ({MAX_DEPTH} levels)",
                                  getattr(node, "col_offset", 0) + 1)
        stack.extend((child, depth + 1) for child in ast.iter_child_nodes(node))


def _fold(node: ast.AST) -> float | None:
    """Evaluate the parts made of numbers only (raises ExpressionError for what cannot be
    evaluated); returns the node's value when it is such a part."""
    if isinstance(node, ast.Constant):
        return float(cast(float, node.value))  # a number: checked by _check
    if isinstance(node, ast.BinOp):
        a, b = _fold(node.left), _fold(node.right)
        if isinstance(node.op, ast.Div) and b == 0:  # whatever the left side will be
            raise ExpressionError(f"division by zero ('{ast.unparse(node)}')", node.col_offset + 1)
        if a is None or b is None:
            return None
        return _arith(type(node.op), a, b, node.col_offset + 1)
    if isinstance(node, ast.UnaryOp) and not isinstance(node.op, ast.Not):
        v = _fold(node.operand)
        return None if v is None else (-v if isinstance(node.op, ast.USub) else v)
    for child in ast.iter_child_nodes(node):
        _fold(child)
    return None
def _dotted(node: ast.expr) -> str | None:
    if isinstance(node, ast.Name):
        return node.id
    if isinstance(node, ast.Attribute):
        base = _dotted(node.value)
        return None if base is None else f"{base}.{node.attr}"
    return None


def _check(node: ast.expr, names: set[str]) -> bool:
    """Validate the node types; returns whether the node is a condition."""
    col = getattr(node, "col_offset", 0) + 1
    if isinstance(node, ast.Constant):
        if isinstance(node.value, bool) or not isinstance(node.value, (int, float)):
            raise ExpressionError(f"only numbers may appear, not {node.value!r}", col)
        if isinstance(node.value, int) and abs(node.value) > 1e300:
            raise ExpressionError("the number is larger than any quantity", col)
        if not math.isfinite(node.value):  # 1e999
            raise ExpressionError("the number is larger than any quantity", col)
        return False
    name = _dotted(node)
    if name is not None:
        if any(not part[:1].isalpha() for part in name.split(".")):
            raise ExpressionError(f"'{name}' is not a name (names start with a letter)", col)
        names.add(name)
        return False
    if isinstance(node, ast.BinOp) and type(node.op) in _BIN_SYMBOL:
        if _check(node.left, names) or _check(node.right, names):
            raise ExpressionError("arithmetic on a condition", col)
        return False
    if isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.USub, ast.UAdd)):
        if _check(node.operand, names):
            raise ExpressionError("a sign in front of a condition", col)
        return False
    if isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.Not):
        _check(node.operand, names)
        return True
    if isinstance(node, ast.Compare) and all(type(op) in _CMP for op in node.ops):
        for part in [node.left, *node.comparators]:
            if _check(part, names):
                raise ExpressionError("comparison of a condition", col)
        return True
    if isinstance(node, ast.BoolOp):
        for v in node.values:
            if not _check(v, names):
                raise ExpressionError("'and' / 'or' join conditions, not numbers", col)
        return True
    raise ExpressionError(f"'{ast.unparse(node)}' is not allowed: use numbers, names, "
                          "+ - * / **, comparisons, and, or, not", col)


def _eval(node: ast.expr, env: dict[str, float]):
    if isinstance(node, ast.Constant):
        return float(cast(float, node.value))
    name = _dotted(node)
    if name is not None:
        return env[name]
    if isinstance(node, ast.BinOp):
        return _arith(type(node.op), float(_eval(node.left, env)), float(_eval(node.right, env)),
                      node.col_offset + 1)
    if isinstance(node, ast.UnaryOp):
        v = _eval(node.operand, env)
        return (not v) if isinstance(node.op, ast.Not) else (-v if isinstance(node.op, ast.USub) else v)
    if isinstance(node, ast.Compare):
        left = _eval(node.left, env)
        for op, right_node in zip(node.ops, node.comparators):
            right = _eval(right_node, env)
            if not _CMP[type(op)](left, right):
                return False
            left = right
        return True
    if isinstance(node, ast.BoolOp):
        vals = (_eval(v, env) for v in node.values)
        return all(vals) if isinstance(node.op, ast.And) else any(vals)
    raise AssertionError("unreachable: checked at parse time")
