"""No test judges the machine's speed: a rule over the test files' syntax trees.

Speed is measured in ``benchmarks/`` as ratios within one run; a test that compares a clock
reading (``time.perf_counter()``, ``time.time()``, ``time.monotonic()``, ...), or a report's
``wall_s`` / ``real_time_factor``, against a number passes or fails with the machine it runs
on. :func:`wall_clock_comparisons` finds such comparisons:

* a *timed* expression is a call of one of :data:`CLOCKS`, a name, attribute or string
  subscript among :data:`TIMED_KEYS`, or a local variable that was given (assigned,
  augmented, appended or extended with) a timed expression — followed to a fixed point
  within each function, so that ``t0 = perf_counter(); ...; dt = perf_counter() - t0;
  times.append(dt); assert np.median(times) < 0.02`` is caught;
* a comparison is flagged when one side is timed and it is an ordering (``<``, ``<=``,
  ``>``, ``>=``), or an equality with a side holding a numeric literal (``== approx(1.0)``).
  An equality between timed quantities (``rtf == duration / wall``) is a consistency
  check, not a speed claim, and stays allowed.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

TESTS = Path(__file__).resolve().parent

#: Calls that read a clock (``module.function`` or a bare name imported from ``time``).
CLOCKS = {"perf_counter", "perf_counter_ns", "time", "time_ns", "monotonic", "monotonic_ns",
          "process_time", "process_time_ns", "thread_time", "thread_time_ns"}
#: Names, attributes and report keys that hold wall-clock measurements.
TIMED_KEYS = {"wall_s", "real_time_factor", "tracked_real_time_factor", "wall", "elapsed"}

_ORDER = (ast.Lt, ast.LtE, ast.Gt, ast.GtE)
_EQUAL = (ast.Eq, ast.NotEq)


def _is_clock_call(node: ast.AST) -> bool:
    if not isinstance(node, ast.Call):
        return False
    f = node.func
    if isinstance(f, ast.Attribute) and f.attr in CLOCKS:
        base = f.value
        return isinstance(base, ast.Name) and base.id in ("time", "_time", "timeit")
    return isinstance(f, ast.Name) and f.id in CLOCKS - {"time"}


def _string_keys(node: ast.AST) -> set[int]:
    """ids of the string constants used as keys: ``x["wall_s"]``, ``x.get("wall_s")``."""
    keys = set()
    for sub in ast.walk(node):
        if isinstance(sub, ast.Subscript) and isinstance(sub.slice, ast.Constant):
            keys.add(id(sub.slice))
        elif isinstance(sub, ast.Call) and isinstance(sub.func, ast.Attribute) and sub.func.attr == "get" \
                and sub.args and isinstance(sub.args[0], ast.Constant):
            keys.add(id(sub.args[0]))
    return keys


def _mentions(node: ast.AST, tainted: set[str]) -> bool:
    """Whether ``node`` contains a clock call, a timed name or key, or a tainted local."""
    keys = _string_keys(node)
    for sub in ast.walk(node):
        if _is_clock_call(sub):
            return True
        if isinstance(sub, ast.Name) and (sub.id in tainted or sub.id in TIMED_KEYS):
            return True
        if isinstance(sub, ast.Attribute) and sub.attr in TIMED_KEYS:
            return True
        if id(sub) in keys and sub.value in TIMED_KEYS:
            return True
    return False


def _has_number(node: ast.AST) -> bool:
    return any(isinstance(s, ast.Constant) and isinstance(s.value, (int, float)) and not isinstance(s.value, bool)
               for s in ast.walk(node))


def _targets(node: ast.AST) -> list[str]:
    out = []
    for sub in ast.walk(node):
        if isinstance(sub, ast.Name):
            out.append(sub.id)
    return out


def _own_nodes(scope: ast.AST):
    """The nodes of ``scope`` outside the functions defined in it."""
    stack = list(ast.iter_child_nodes(scope))
    while stack:
        node = stack.pop()
        yield node
        if not isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda, ast.ClassDef)):
            stack.extend(ast.iter_child_nodes(node))


def _assigned(target: ast.AST, value: ast.AST, tainted: set[str]) -> set[str]:
    """The names of ``target`` given a timed part of ``value`` (tuples element by element)."""
    if isinstance(target, (ast.Tuple, ast.List)) and isinstance(value, (ast.Tuple, ast.List)) \
            and len(target.elts) == len(value.elts):
        out: set[str] = set()
        for t, v in zip(target.elts, value.elts):
            out |= _assigned(t, v, tainted)
        return out
    return set(_targets(target)) if _mentions(value, tainted) else set()


def _taint(scope: ast.AST, inherited: frozenset[str] = frozenset()) -> set[str]:
    """Locals of ``scope`` that hold timed values (to a fixed point)."""
    tainted: set[str] = set(inherited)
    nodes = list(_own_nodes(scope))
    while True:
        before = len(tainted)
        for node in nodes:
            if isinstance(node, ast.Assign):
                for t in node.targets:
                    tainted |= _assigned(t, node.value, tainted)
            elif isinstance(node, (ast.AnnAssign, ast.AugAssign)) and node.value is not None:
                tainted |= _assigned(node.target, node.value, tainted)
            elif isinstance(node, ast.NamedExpr) and _mentions(node.value, tainted):
                tainted.add(node.target.id)
            elif isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) \
                    and node.func.attr in ("append", "extend", "add", "insert") \
                    and isinstance(node.func.value, ast.Name) \
                    and any(_mentions(a, tainted) for a in node.args):
                tainted.add(node.func.value.id)
            elif isinstance(node, (ast.For, ast.comprehension)) and _mentions(node.iter, tainted):
                tainted.update(_targets(node.target))
        if len(tainted) == before:
            return tainted


def _claims(scope: ast.AST):
    """The comparisons that a test asserts: under ``assert``, or an ``if`` that fails the test."""
    for node in _own_nodes(scope):
        if isinstance(node, ast.Assert):
            yield from (c for c in ast.walk(node.test) if isinstance(c, ast.Compare))
        elif isinstance(node, ast.If) and any(
                isinstance(s, ast.Raise) or (isinstance(s, ast.Expr) and isinstance(s.value, ast.Call)
                                             and ast.unparse(s.value.func) == "pytest.fail")
                for s in node.body):
            yield from (c for c in ast.walk(node.test) if isinstance(c, ast.Compare))


def wall_clock_comparisons(source: str, filename: str = "<test>") -> list[str]:
    """``file:line: the comparison`` for every asserted comparison of a timed value (module
    doc); a loop's deadline (``while time.monotonic() < end``) is not a claim."""
    tree = ast.parse(source, filename)
    module = frozenset(_taint(tree))
    scopes = [tree] + [n for n in ast.walk(tree) if isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef))]
    found: dict[int, str] = {}
    for scope in scopes:
        tainted = module if scope is tree else _taint(scope, module)
        for node in _claims(scope):
            sides = [node.left, *node.comparators]
            for op, a, b in zip(node.ops, sides, sides[1:]):
                if not (_mentions(a, tainted) or _mentions(b, tainted)):
                    continue
                if isinstance(op, _ORDER) or (isinstance(op, _EQUAL) and (_has_number(a) or _has_number(b))):
                    found[node.lineno] = f"{filename}:{node.lineno}: {ast.unparse(node)}"
    return [found[k] for k in sorted(found)]


def test_no_test_compares_a_clock_against_a_number():
    offenders = []
    for path in sorted(TESTS.rglob("*.py")):
        if path.name == Path(__file__).name:
            continue
        offenders += wall_clock_comparisons(path.read_text(), str(path.relative_to(TESTS.parent)))
    assert not offenders, "speed is measured in benchmarks/, not asserted in tests:\n" + "\n".join(offenders)


@pytest.mark.parametrize("code", [
    "import time\ndef test():\n    t0 = time.perf_counter()\n    work()\n    assert time.perf_counter() - t0 < 1.0\n",
    "import time\ndef test():\n    times = []\n    for _ in range(3):\n        t0 = time.perf_counter()\n"
    "        work()\n        times.append(time.perf_counter() - t0)\n    assert np.median(times) < 0.02\n",
    "def test(report):\n    assert report['wall_s'] < report['duration_s'] / 3\n",
    "def test(report):\n    assert report['real_time_factor'] > 8\n",
    "def test(result):\n    assert result.wall_s <= 10\n",
    "from time import perf_counter\ndef test():\n    s = perf_counter()\n    elapsed = perf_counter() - s\n"
    "    assert elapsed == pytest.approx(0.5, abs=0.1)\n",
    "import time\ndef test():\n    start = time.time()\n    run()\n    assert 2.0 > time.time() - start\n",
    "import time\ndef test():\n    t0 = time.monotonic()\n    run()\n    if time.monotonic() - t0 > 5:\n"
    "        pytest.fail('slow')\n",
])
def test_the_rule_catches_speed_claims(code):
    assert wall_clock_comparisons(code), code


@pytest.mark.parametrize("code", [
    "def test(rep):\n    assert rep['real_time_factor'] == rep['duration_s'] / rep['wall_s']\n",
    "def test(world):\n    t0 = world.time\n    world.fast_forward(600.0)\n    assert world.time - t0 == 600.0\n",
    "def test(report):\n    assert report['duration_s'] > 180.0\n",
    "def test(report):\n    assert 'wall_s' in report\n",
    "import time\ndef test():\n    end = time.monotonic() + 60\n"
    "    while busy() and time.monotonic() < end:\n        pass\n",
    "KEYS = {'wall_s', 'duration_s'}\ndef test(rep):\n    assert KEYS <= set(rep)\n",
])
def test_the_rule_allows_what_is_not_a_speed_claim(code):
    assert not wall_clock_comparisons(code), code
