"""Every malformed task file gets its own clear message at file:line:column, never a traceback.

Each file in tests/malformed/ states on its first line what `fondue validate` must say:
``# expect: L:C: message | hint text | ...`` — a part with ``L:C:`` must be an error line at
that position containing the message; a part without must appear somewhere in the output.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

MALFORMED = sorted((Path(__file__).parent / "malformed").glob("*.yaml"))


def expectations(path: Path) -> list[tuple[str | None, str]]:
    first = path.read_text().splitlines()[0]
    assert first.startswith("# expect: "), f"{path.name} must start with '# expect: ...'"
    parts = []
    for part in first[len("# expect: "):].split(" | "):
        m = re.match(r"^(\d+:\d+): (.*)$", part)
        parts.append((m.group(1), m.group(2)) if m else (None, part))
    return parts


def test_there_are_at_least_fifteen_malformed_files():
    assert len(MALFORMED) >= 15


@pytest.mark.parametrize("path", MALFORMED, ids=lambda p: p.stem)
def test_malformed_file_gets_its_message(path, run_cli):
    res = run_cli("validate", str(path))
    assert res.code != 0
    text = res.out + res.err
    assert "Traceback" not in text
    lines = text.splitlines()
    for where, message in expectations(path):
        if where is None:
            assert message in text, f"expected {message!r} in:\n{text}"
        else:
            prefix = f"{path}:{where}: error: "
            hits = [ln for ln in lines if ln.startswith(prefix)]
            assert any(message in ln for ln in hits), f"expected {prefix}...{message!r} in:\n{text}"


@pytest.mark.parametrize("path", MALFORMED, ids=lambda p: p.stem)
def test_plan_refuses_malformed_files_too(path, run_cli):
    res = run_cli("plan", str(path))
    assert res.code in (2, 3)
    assert "Traceback" not in res.err
    assert f"{path}" in res.err


def test_every_mistake_of_a_file_is_reported_at_once(tmp_path, run_cli):
    bad = tmp_path / "many.yaml"
    bad.write_text(
        "fondue: 1\n"
        "duration: 3.0\n"
        "planner: {knot_dt: 0.007, contol_weight: 1e-6}\n"
        "arms:\n"
        "  right:\n"
        "    goal: {position: [0.5, 0.1], orientation: {w: 0, x: 0, y: 0, z: 0}}\n"
        "  left:\n"
        "    goal: {position: [3.0, 0, 0.3]}\n"
        "constraints:\n"
        "  - {type: via, arm: rigth, at: 1.5, position: [0.5, 0, 0.2]}\n"
        "  - {type: wobble, arm: right}\n"
        "tracking: {controller: pid}\n"
    )
    res = run_cli("validate", str(bad))
    assert res.code == 2
    errors = [ln for ln in res.err.splitlines() if ": error: " in ln]
    expected = [
        (3, "does not divide duration"),
        (3, "unknown key 'contol_weight'"),
        (6, "goal.position must be a list of 3 numbers"),
        (6, "zero norm"),
        (8, "cannot reach its goal pose"),
        (10, "unknown arm 'rigth'"),
        (10, "at = 1.5 is outside the motion"),
        (11, "'wobble' is not"),
        (12, "tracking.controller must be one of"),
    ]
    for line, message in expected:
        assert any(ln.startswith(f"{bad}:{line}:") and message in ln for ln in errors), (line, message, errors)
    assert len(errors) == len(expected)


def test_missing_file_is_an_error_not_a_traceback(run_cli, tmp_path):
    res = run_cli("validate", str(tmp_path / "nope.yaml"))
    assert res.code == 2
    assert "no such file" in res.err
