"""The README's quick start stays true: CI runs exactly its test command."""

from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def quick_start_commands() -> list[str]:
    text = (ROOT / "README.md").read_text()
    block = text.split("## Quick start", 1)[1].split("```", 2)[1]
    return [ln.strip() for ln in block.splitlines()[1:] if ln.strip() and not ln.startswith("#")]


def test_quick_start_is_two_commands():
    commands = quick_start_commands()
    assert len(commands) == 2
    assert commands[0].startswith("pip install -e .") and "fondue " in commands[0]
    assert commands[1].startswith('pip install -e ".[test') and "pytest" in commands[1]


def test_ci_runs_the_readme_test_command_verbatim():
    ci = (ROOT / ".ci" / "run").read_text().splitlines()
    assert quick_start_commands()[1] in [ln.strip() for ln in ci]


def test_the_first_command_names_an_existing_task():
    first = quick_start_commands()[0]
    task = next(w for w in first.split() if w.startswith("tasks/"))
    assert (ROOT / task).exists()
