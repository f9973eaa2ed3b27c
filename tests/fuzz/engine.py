"""Run mutants through the real CLI (in this process, as `fondue` would) and judge each one.

The contract every mutant is held to:

* a **clean error with a location** — exit 2 (malformed) or 3 (infeasible) with at least one
  ``file:line:column: error:`` line — or a **valid plan**: exit 0 and a plan file whose every
  constraint, start and goal is satisfied;
* never exit 70 ("internal error") nor an exception out of the CLI, nor a numpy warning;
* no output file (nor a temporary one) for a command that failed;
* nothing slower than :data:`SLOW_S` (a mutant past :data:`GUARD_S` is stopped: a hang).

Damaged logs: ``log inspect`` must say damaged or truncated (exit 1), ``log repair`` must
succeed and write a log every reader accepts (CRCs checked), keeping the messages of every
untouched chunk (orphans — intact messages of a channel that only a damaged chunk defined,
in a log without an intact summary — are counted apart), ``log plot`` must draw or refuse
cleanly.
"""

from __future__ import annotations

import contextlib
import io
import json
import re
import shutil
import signal
import time
from dataclasses import dataclass, field
from pathlib import Path

from tests.fuzz.damage import DamagedLog
from tests.fuzz.mutants import Mutant

ROOT = Path(__file__).resolve().parents[2]
TASKS = ROOT / "tasks"
SLOW_S = 5.0  # s: the contract's limit per mutant (reported by `python -m tests.fuzz`)
GUARD_S = 60.0  # s: a mutant still running is stopped and counted as a hang
LOCATED = re.compile(r"^\S.*:\d+:\d+: error: ", re.M)


class Hang(BaseException):
    """Raised by the guard's alarm: a BaseException, so that the CLI's catch-all (which turns
    any Exception into "internal error") lets it through."""


@dataclass
class Outcome:
    label: str
    verdict: str  # valid | clean | crash | hang | unclean
    code: int | None
    seconds: float
    problem: str = ""  # what broke the contract
    output: str = ""  # the CLI's stderr (head), for a report
    recovered: int | None = None  # logs: messages in the repaired log
    ideal: int | None = None
    orphans: int | None = None
    slowest: str = ""  # logs: the slowest of the commands run on it

    @property
    def slow(self) -> bool:
        return self.seconds > SLOW_S


def cli(*args: str) -> tuple[int | None, str, str, BaseException | None]:
    """`fondue ARGS` through the real entry point: (exit code, stdout, stderr, escaped exception)."""
    from fondue_cli.cli import main

    out, err = io.StringIO(), io.StringIO()
    code: int | None = None
    escaped: BaseException | None = None
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            main(list(args))
            code = 0
        except SystemExit as exc:
            code = exc.code if isinstance(exc.code, int) else 1
        except Hang:
            raise
        except BaseException as exc:
            escaped = exc
    return code, out.getvalue(), err.getvalue(), escaped


@contextlib.contextmanager
def guard(seconds: float = GUARD_S):
    def alarm(signum, frame):
        raise Hang()

    old = signal.signal(signal.SIGALRM, alarm)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)


def _timed(*args: str) -> tuple[int | None, str, str, BaseException | None, float, bool]:
    t0 = time.perf_counter()
    try:
        with guard():
            code, out, err, escaped = cli(*args)
        hung = False
    except Hang:
        code, out, err, escaped, hung = None, "", "", None, True
    return code, out, err, escaped, time.perf_counter() - t0, hung


def _broken(code, out: str, err: str, escaped) -> str:
    """A crash's description, or ''."""
    if escaped is not None:
        return f"exception out of the CLI: {type(escaped).__name__}: {escaped}"
    if code == 70 or "internal error" in err:
        return "internal error (exit 70)"
    if "Traceback" in out + err:
        return "a traceback"
    return ""


def _strays(folder: Path, keep: set[str]) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name not in keep)


def run_task_mutant(m: Mutant, work: Path, plan: bool = True) -> Outcome:
    """``fondue plan MUTANT --knots -o plan.json`` (or ``validate --no-plan``)."""
    folder = work / "task"
    shutil.rmtree(folder, ignore_errors=True)
    folder.mkdir(parents=True)
    path = folder / m.source
    path.write_bytes(m.data)
    out_file = folder / "plan.json"
    args = ("plan", str(path), "--knots", "-o", str(out_file)) if plan else ("validate", "--no-plan", str(path))
    code, out, err, escaped, seconds, hung = _timed(*args)
    o = Outcome(m.label, "", code, seconds, output=err[:2000])
    if hung:
        o.verdict, o.problem = "hang", f"still running after {GUARD_S:g} s"
        return o
    crash = _broken(code, out, err, escaped)
    if crash:
        o.verdict, o.problem = "crash", crash
        return o
    problems = []
    if "RuntimeWarning" in err or "RuntimeWarning" in out:
        problems.append("a numpy warning reached the user")
    stray = _strays(folder, {m.source, "plan.json"})
    if stray:
        problems.append(f"left {stray}")
    if code == 0:
        if plan:
            problems += _valid_plan(out_file)
        o.verdict = "valid"
    elif code in (2, 3):
        if not LOCATED.search(err):
            problems.append("no file:line:column in the error")
        if out_file.exists():
            problems.append("wrote the plan file though it failed")
        o.verdict = "clean"
    else:
        problems.append(f"exit code {code}")
    if problems:
        o.verdict, o.problem = "unclean", "; ".join(problems)
    return o


def _valid_plan(path: Path) -> list[str]:
    if not path.exists():
        return ["exit 0 without the plan file"]
    try:
        d = json.loads(path.read_text())
    except ValueError as err:
        return [f"the plan file is not JSON: {err}"]
    missed = [e for e in d.get("constraints", []) + d.get("boundary", []) if not e.get("satisfied")]
    return [f"exit 0 with {len(missed)} constraint(s) missed"] if missed else []


def run_recipe_mutant(m: Mutant, work: Path, scene: bool = False, plan: bool = False) -> Outcome:
    """``fondue validate [--no-plan] RECIPE`` of a mutated recipe (or of the recipe with a
    mutated scene)."""
    folder = work / "recipe"
    shutil.rmtree(folder, ignore_errors=True)
    shutil.copytree(TASKS / "scenes", folder / "scenes")
    recipe = folder / "fondue.yaml"
    if scene:
        recipe.write_bytes((TASKS / "fondue.yaml").read_bytes())
        (folder / "scenes" / "fonduebot.yaml").write_bytes(m.data)
    else:
        recipe.write_bytes(m.data)
    args = ("validate", str(recipe)) if plan else ("validate", "--no-plan", str(recipe))
    code, out, err, escaped, seconds, hung = _timed(*args)
    o = Outcome(m.label, "", code, seconds, output=err[:2000])
    if hung:
        o.verdict, o.problem = "hang", f"still running after {GUARD_S:g} s"
        return o
    crash = _broken(code, out, err, escaped)
    if crash:
        o.verdict, o.problem = "crash", crash
        return o
    problems = []
    if "RuntimeWarning" in err:
        problems.append("a numpy warning reached the user")
    if code == 0:
        o.verdict = "valid"
    elif code in (2, 3):
        o.verdict = "clean"
        if not LOCATED.search(err):
            problems.append("no file:line:column in the error")
    else:
        problems.append(f"exit code {code}")
    if problems:
        o.verdict, o.problem = "unclean", "; ".join(problems)
    return o


def _messages(path: Path) -> int:
    """Messages of a log read by the MCAP project's reader, CRCs checked."""
    from mcap.reader import make_reader

    with open(path, "rb") as f:
        return sum(1 for _ in make_reader(f, validate_crcs=True).iter_messages())


def run_damaged_log(d: DamagedLog, work: Path, plot: bool = False, view: bool = False) -> Outcome:
    folder = work / "log"
    shutil.rmtree(folder, ignore_errors=True)
    folder.mkdir(parents=True)
    path = folder / "run.mcap"
    path.write_bytes(d.data)
    fixed = folder / "fixed.mcap"
    total = 0.0  # the slowest command's seconds
    problems: list[str] = []
    o = Outcome(d.label, "", None, 0.0, ideal=d.ideal)
    steps = [("inspect", str(path)), ("repair", str(path), "-o", str(fixed))]
    if plot:
        steps.append(("plot", str(path), "-o", str(folder / "p.png")))
    if view:
        steps.append(("view", str(path), "--rrd", str(folder / "v.rrd")))
    for args in steps:
        code, out, err, escaped, seconds, hung = _timed("log", *args)
        if seconds > total:  # the contract is per command
            total, o.slowest = seconds, f"log {args[0]}"
        if hung:
            o.verdict, o.problem, o.seconds = "hang", f"log {args[0]} still running after {GUARD_S:g} s", total
            return o
        crash = _broken(code, out, err, escaped)
        if crash:
            o.verdict, o.problem, o.seconds, o.output = "crash", f"log {args[0]}: {crash}", total, err[:2000]
            return o
        if args[0] == "inspect" and code != 1:
            problems.append(f"log inspect exit {code}: {'called complete' if code == 0 else err[:200]}")
        elif args[0] == "repair":
            o.code = code
            if code != 0:
                problems.append(f"log repair exit {code}: {err[:200]}")
            else:
                try:
                    o.recovered = _messages(fixed)
                except Exception as err_:
                    problems.append(f"the repaired log does not read: {err_}")
                m = re.search(r"(\d+) intact messages of channels defined only in a damaged chunk", out)
                o.orphans = int(m.group(1)) if m else 0
                if o.recovered is not None and o.recovered + o.orphans < d.ideal:
                    problems.append(f"repair kept {o.recovered} (+{o.orphans} orphans) of the {d.ideal} "
                                    "messages of untouched chunks")
        elif code not in (0, 1):
            problems.append(f"log {args[0]} exit {code}")
        elif code == 1 and args[0] != "inspect" and Path(args[-1]).exists():
            problems.append(f"log {args[0]} failed but wrote its output")
    stray = [s for s in _strays(folder, {"run.mcap", "fixed.mcap", "p.png", "v.rrd"})]
    if stray:
        problems.append(f"left {stray}")
    o.seconds = total
    o.verdict = "unclean" if problems else "clean"
    o.problem = "; ".join(problems)
    return o


@dataclass
class Tally:
    """The figures of a run of the fuzzer (the README's reliability section)."""

    outcomes: list[Outcome] = field(default_factory=list)

    def add(self, o: Outcome) -> Outcome:
        self.outcomes.append(o)
        return o

    def count(self, kind: str, verdict: str | None = None) -> int:
        return sum(1 for o in self.of(kind) if verdict is None or o.verdict == verdict)

    def of(self, kind: str) -> list[Outcome]:
        return [o for o in self.outcomes if (o.label.startswith("log [") == (kind == "log"))]

    def bad(self) -> list[Outcome]:
        return [o for o in self.outcomes if o.verdict in ("crash", "hang", "unclean")]

    def table(self) -> str:
        files = self.of("file")
        logs = self.of("log")
        slow = [o for o in self.outcomes if o.slow and o.verdict != "hang"]

        def over(group) -> int:
            return sum(1 for o in group if o.slow and o.verdict != "hang")

        lines = [
            f"input mutants: {len(files)} tried, {self.count('file', 'clean')} clean errors with a location, "
            f"{self.count('file', 'valid')} valid plans, {self.count('file', 'crash')} crashes, "
            f"{self.count('file', 'hang')} hangs (stopped at {GUARD_S:g} s), {over(files)} over {SLOW_S:g} s, "
            f"{self.count('file', 'unclean')} other contract failures",
        ]
        if logs:
            rec = sum(o.recovered or 0 for o in logs)
            ideal = sum(o.ideal or 0 for o in logs)
            orph = sum(o.orphans or 0 for o in logs)
            lines.append(
                f"damaged logs: {len(logs)} tried, {self.count('log', 'clean')} clean, {self.count('log', 'crash')} "
                f"crashes, {self.count('log', 'hang')} hangs, {over(logs)} over {SLOW_S:g} s, "
                f"{self.count('log', 'unclean')} other contract failures; messages recovered "
                f"{rec} of the ideal {ideal} ({100.0 * rec / ideal if ideal else 100:.2f} %; {orph} orphans)")
        worst = max(self.outcomes, key=lambda o: o.seconds, default=None)
        if worst is not None:
            lines.append(f"slowest: {worst.seconds:.2f} s ({worst.slowest or 'the command'} of "
                         f"{worst.label[:100]}); {len(slow)} over {SLOW_S:g} s"
                         + (f": {', '.join(sorted({o.slowest or 'input' for o in slow}))}" if slow else ""))
        return "\n".join(lines)
