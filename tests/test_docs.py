"""The docs stand alone: no reference to files outside the repository, every relative link
resolves, and every key of the plan file and of the run report is described in docs/."""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

from fondue_cli.output.planfile import plan_dict
from fondue_cli.planning.plan import plan_task
from fondue_cli.task.load import load_task
from fondue_cli.task.recipe import is_recipe

ROOT = Path(__file__).resolve().parents[1]
DOCS = sorted((ROOT / "docs").glob("*.md"))
PAGES = [ROOT / "README.md", *DOCS]
OUTSIDE = ("../shared", "shared/spec")
LINK = re.compile(r"\[[^\]]*\]\(([^)\s]+)(?:\s+\"[^\"]*\")?\)")


def _prose(path: Path) -> list[tuple[int, str]]:
    """(line number, line) of a Markdown file outside fenced code blocks."""
    out, fenced = [], False
    for i, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
        if line.lstrip().startswith("```"):
            fenced = not fenced
        elif not fenced:
            out.append((i, line))
    return out


def test_nothing_refers_to_files_outside_the_repository():
    files = PAGES + sorted((ROOT / "fondue_cli").rglob("*.py"))
    assert len(files) > 100
    found = [f"{p.relative_to(ROOT)}:{i}: {line.strip()}"
             for p in files for i, line in enumerate(p.read_text(encoding="utf-8").splitlines(), 1)
             if any(s in line for s in OUTSIDE)]
    assert not found, "the docs and the code must stand alone:\n" + "\n".join(found)


def test_every_relative_link_of_the_readme_and_the_docs_resolves():
    links = 0
    broken = []
    for page in PAGES:
        for i, line in _prose(page):
            for target in LINK.findall(line):
                if re.match(r"[a-z][a-z0-9+.-]*:", target) or target.startswith("#"):
                    continue  # a URL (https:, mailto:) or an anchor on the same page
                links += 1
                if not (page.parent / target.split("#", 1)[0]).exists():
                    broken.append(f"{page.relative_to(ROOT)}:{i}: {target}")
    assert links >= 8  # README -> docs, docs -> each other
    assert not broken, "links to files that do not exist:\n" + "\n".join(broken)


def test_the_link_check_sees_a_broken_link(tmp_path):
    page = tmp_path / "page.md"
    page.write_text("see [x](missing.md) and [y](page.md#top), [z](https://x.org)\n```\n[no](code.md)\n```\n")
    targets = [t for _, line in _prose(page) for t in LINK.findall(line)]
    assert targets == ["missing.md", "page.md#top", "https://x.org"]


def _documented(doc: Path, keys: set[str]) -> list[str]:
    """The keys that ``doc`` never writes as a word of a code span (`key`, `arms.NAME.key`)."""
    spans = [s for _, line in _prose(doc) for s in re.findall(r"`([^`]+)`", line)]
    return sorted(k for k in keys
                  if not any(re.search(rf"(^|[^a-z0-9_]){re.escape(k)}([^a-z0-9_]|$)", s) for s in spans))


@pytest.fixture(scope="module")
def plan_files() -> list[dict]:
    tasks = [p for p in sorted((ROOT / "tasks").glob("*.yaml")) if not is_recipe(p)]
    assert len(tasks) >= 10
    return [plan_dict(plan_task(load_task(p)), knots=True) for p in tasks]


def test_every_key_of_the_plan_file_is_described(plan_files):
    keys: set[str] = set()
    for d in plan_files:
        keys |= set(d)
        for arm in d["arms"].values():
            keys |= set(arm)
        for entry in d["constraints"] + d["boundary"]:
            keys |= set(entry)
        keys |= set(d["solver"])
    assert {"max_off_line_m", "min_distance", "window", "name", "orientation_error_rad"} <= keys
    assert _documented(ROOT / "docs" / "task-format.md", keys) == []


def _dict_keys(node: ast.AST) -> set[str]:
    return {k.value for d in ast.walk(node) if isinstance(d, ast.Dict)
            for k in d.keys if isinstance(k, ast.Constant) and isinstance(k.value, str)}


def _output_keys(function: ast.FunctionDef) -> set[str]:
    """The keys of the dicts a builder returns or stores as ``out[KEY] = {...}`` (not of its
    scratch dicts)."""
    keys: set[str] = set()
    for node in ast.walk(function):
        if isinstance(node, ast.Return) and node.value is not None:
            keys |= _dict_keys(node.value)
        elif isinstance(node, ast.Assign) and any(isinstance(t, ast.Subscript) for t in node.targets):
            keys |= _dict_keys(node.value)
    return keys


def _functions(*names: str) -> dict[str, ast.FunctionDef]:
    found = {}
    for path in sorted((ROOT / "fondue_cli").rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.FunctionDef) and node.name in names:
                found[node.name] = node
    missing = set(names) - set(found)
    assert not missing, f"the run report's builders moved or were renamed: {sorted(missing)} (update this test)"
    return found


def _report_additions() -> set[str]:
    """Keys set as ``report["KEY"] = ...`` (the franka backend's additions), and the keys of
    the dicts assigned so."""
    keys: set[str] = set()
    for path in sorted((ROOT / "fondue_cli").rglob("*.py")):
        if path.name == "check.py":  # `fondue check` writes a report of its own
            continue
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Assign):
                for target in node.targets:
                    if isinstance(target, ast.Subscript) and isinstance(target.slice, ast.Constant) and \
                            isinstance(target.slice.value, str) and "report" in ast.unparse(target.value):
                        keys.add(target.slice.value)
                        keys |= _dict_keys(node.value)
    return keys


def test_every_key_of_the_run_report_is_described():
    builders = _functions("build_report", "arm_figures", "build_recipe_report", "_arm_figures",
                          "robots_figures", "realtime_figures", "step_entry")
    keys = set().union(*(_output_keys(f) for f in builders.values())) | _report_additions()
    keys |= {"median", "p95", "p99", "max", "final"}  # the statistics (run/report.py's _stats)
    assert {"stop_kind", "steps", "attempts", "tracked_motion_s", "spilled", "robots", "realtime",
            "fault", "whole_run", "robot_message", "gravity_model_difference_nm",
            "command_success_rate"} <= keys
    assert _documented(ROOT / "docs" / "run-report.md", keys) == []


def test_the_key_check_sees_an_undocumented_key(tmp_path):
    doc = tmp_path / "doc.md"
    doc.write_text("| `fondue` | ... | `robots.NAME` | `cycle_us` (...), `min`, `final` |\n")
    assert _documented(doc, {"fondue", "robots", "cycle_us", "final", "new_key", "cycle"}) == ["cycle", "new_key"]
