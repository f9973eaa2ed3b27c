"""Small arithmetic and comparison expressions of recipes: ``pot_temperature >= 73``,
``70 * persons``, ``caquelon.wine_ml >= 0.9 * 70 * persons and elapsed_s < 600``.

Parsed once, at load time, with Python's own parser and a whitelist of node types (numbers,
names, dotted names, + - * / ** and unary minus, comparisons, and / or / not, parentheses),
so a typo is reported at its file:line:column before anything moves; evaluated at run time
against a mapping of names to numbers. Nothing else — no calls, no attributes of Python
objects — can be expressed.
"""

from __future__ import annotations

import ast
import operator
from dataclasses import dataclass

from fondue_cli.exceptions import ExpressionError

_BIN = {ast.Add: operator.add, ast.Sub: operator.sub, ast.Mult: operator.mul,
        ast.Div: operator.truediv, ast.Pow: operator.pow}
_CMP = {ast.Lt: operator.lt, ast.LtE: operator.le, ast.Gt: operator.gt, ast.GtE: operator.ge,
        ast.Eq: operator.eq, ast.NotEq: operator.ne}


@dataclass(frozen=True)
class Expression:
    """A parsed expression: its text, the names it reads, and whether it is a condition."""

    text: str
    tree: ast.expr
    names: frozenset[str]
    is_condition: bool

    def evaluate(self, env: dict[str, float]) -> float | bool:
        """The value with the names of ``env`` (KeyError names a missing one)."""
        return _eval(self.tree, env)

    def __str__(self) -> str:
        return self.text


def parse(text: str | int | float, want: str = "any") -> Expression:
    """Parse ``text``; ``want`` is ``"number"``, ``"condition"`` or ``"any"``."""
    if isinstance(text, bool):
        raise ExpressionError("a boolean is not an expression")
    src = str(text)
    try:
        tree = ast.parse(src, mode="eval").body
    except SyntaxError as err:
        raise ExpressionError(f"cannot read '{src}': {err.msg}", (err.offset or 1)) from None
    names: set[str] = set()
    cond = _check(tree, names)
    if want == "number" and cond:
        raise ExpressionError(f"'{src}' is a condition where a number is expected")
    if want == "condition" and not cond:
        raise ExpressionError(f"'{src}' is a number where a condition (e.g. 'x >= 73') is expected")
    return Expression(src, tree, frozenset(names), cond)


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
        return False
    name = _dotted(node)
    if name is not None:
        if any(not part[:1].isalpha() for part in name.split(".")):
            raise ExpressionError(f"'{name}' is not a name (names start with a letter)", col)
        names.add(name)
        return False
    if isinstance(node, ast.BinOp) and type(node.op) in _BIN:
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
        return node.value
    name = _dotted(node)
    if name is not None:
        return env[name]
    if isinstance(node, ast.BinOp):
        return _BIN[type(node.op)](_eval(node.left, env), _eval(node.right, env))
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
