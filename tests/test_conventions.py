"""The command line's conventions (issue 14): one table of exit codes (in the code, README.md
and `fondue --help`), `--json` for plan and validate, "did you mean" for a mistyped command,
documented shell completion, help text for every option, complete package metadata, and no
Rerun analytics banner."""

from __future__ import annotations

import json
import os
import re
import shutil
import socket
import subprocess
import sys
import tomllib
from pathlib import Path

import click
import pytest

from fondue_cli.cli import COMMANDS, COMPLETION, cli
from fondue_cli.errors import EXIT_CODES, exit_code_table

ROOT = Path(__file__).resolve().parents[1]
TASKS = ROOT / "tasks"
MALFORMED = ROOT / "tests" / "malformed"
README = (ROOT / "README.md").read_text(encoding="utf-8")


def _section(text: str, title: str) -> str:
    return text.split(f"## {title}\n", 1)[1].split("\n## ", 1)[0]


def _words(text: str) -> str:
    return " ".join(text.split())


# -- exit codes -----------------------------------------------------------------------------

def test_the_readme_has_the_codes_exit_code_table():
    assert exit_code_table() in _section(README, "Exit codes")
    assert list(EXIT_CODES) == [0, 1, 2, 3, 4, 70, 130]


def test_fondue_help_lists_every_exit_code(run_cli):
    res = run_cli("--help")
    assert res.code == 0
    text = _words(res.out.split("Exit codes:", 1)[1])
    for code, meaning in EXIT_CODES.items():
        assert f"{code} {_words(meaning)}" in text


def test_every_exit_code_the_code_uses_is_in_the_table():
    """Every literal exit status in fondue_cli (``exit_code=N``, ``sys.exit(N)``, ``*_EXIT = N``)."""
    found: dict[int, str] = {}
    pattern = re.compile(r"exit_code=(\d+)|sys\.exit\((\d+)\)|_EXIT = (\d+)")
    for path in sorted((ROOT / "fondue_cli").rglob("*.py")):
        for i, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
            for m in pattern.finditer(line):
                found.setdefault(int(next(g for g in m.groups() if g)), f"{path.relative_to(ROOT)}:{i}")
    assert {1, 2, 3, 4, 70, 130} <= set(found)
    stray = {code: where for code, where in found.items() if code not in EXIT_CODES}
    assert not stray, f"exit codes missing from EXIT_CODES (fondue_cli/errors.py): {stray}"


# -- did you mean ---------------------------------------------------------------------------

@pytest.mark.parametrize("args, said", [
    (("plam",), "No such command 'plam'. Did you mean 'plan'?"),
    (("valdate", "x.yaml"), "No such command 'valdate'. Did you mean 'validate'?"),
    (("log", "inspct", "x.mcap"), "No such command 'inspct'. Did you mean 'inspect'?"),
    (("sensor", "raed"), "No such command 'raed'. Did you mean 'read'?"),
])
def test_a_mistyped_command_gets_the_closest_name(run_cli, args, said):
    res = run_cli(*args)
    assert res.code == 2
    assert said in res.err and res.out == ""


def test_a_name_far_from_every_command_gets_no_guess(run_cli):
    res = run_cli("xyzzy")
    assert res.code == 2 and "No such command 'xyzzy'." in res.err and "Did you mean" not in res.err


# -- help for every option ------------------------------------------------------------------

def _commands() -> list[tuple[str, click.Command]]:
    ctx = click.Context(cli)
    out: list[tuple[str, click.Command]] = [("fondue", cli)]

    def walk(group: click.Group, path: str) -> None:
        for name in group.list_commands(ctx):
            cmd = group.get_command(ctx, name)
            assert cmd is not None
            out.append((f"{path} {name}", cmd))
            if isinstance(cmd, click.Group):
                walk(cmd, f"{path} {name}")

    walk(cli, "fondue")
    return out


def test_every_option_of_every_command_has_help():
    commands = _commands()
    assert {c.split()[1] for c, _ in commands[1:]} >= set(COMMANDS)
    assert len(commands) >= 15  # the groups' subcommands too
    options = [(c, p) for c, cmd in commands for p in cmd.params if isinstance(p, click.Option)]
    assert len(options) >= 50
    missing = [f"{c} {'/'.join(p.opts)}" for c, p in options if not (p.help or "").strip()]
    assert missing == [], f"options without help text: {missing}"
    assert all((cmd.help or cmd.short_help or "").strip() for _, cmd in commands)


# -- --json ---------------------------------------------------------------------------------

def test_plan_json_is_the_summary_and_nothing_else(run_cli, tmp_path):
    out = tmp_path / "plan.json"
    res = run_cli("plan", str(TASKS / "two-arms-meet.yaml"), "--json", "-o", str(out))
    assert res.code == 0
    d = json.loads(res.out)  # the whole of stdout is one object
    assert d["ok"] is True and d["exit_code"] == 0 and d["task"] == "two-arms-meet"
    assert set(d["arms"]) == {"left", "right"}
    assert d["wrote"] == [str(out)] and out.exists()
    plan_file = json.loads(out.read_text())
    for arm, figures in d["arms"].items():
        assert figures["goal_error_m"] < 1e-6 and figures["path_m"] > 0.1
        assert figures["joints"]["peak_speed"] == plan_file["arms"][arm]["joints"]["peak_speed"]
    assert [c["index"] for c in d["constraints"]] == [c["index"] for c in plan_file["constraints"]]
    assert all(c["satisfied"] for c in d["constraints"])
    assert d["solver"]["status"] == "solved"


@pytest.mark.parametrize("task, code, lines", [
    (MALFORMED / "unknown-arm.yaml", 2, None),
    (MALFORMED / "contradiction.yaml", 3, [7, 11]),
])
def test_plan_json_of_a_task_that_cannot_be_planned_is_its_diagnostics(run_cli, tmp_path, task, code, lines):
    out = tmp_path / "plan.json"
    res = run_cli("plan", str(task), "--json", "-o", str(out))
    assert res.code == code
    d = json.loads(res.out)
    assert d == {"ok": False, "exit_code": code, "diagnostics": d["diagnostics"]}
    assert d["diagnostics"] and all(set(x) == {"file", "line", "column", "message", "hint"} for x in d["diagnostics"])
    assert all(x["file"] == str(task) for x in d["diagnostics"])
    if lines:
        assert [x["line"] for x in d["diagnostics"] if x["line"]] == lines
    else:
        assert d["diagnostics"][0]["line"] is not None and d["diagnostics"][0]["message"]
    assert not out.exists()


def test_validate_json_reports_each_file(run_cli):
    good, bad = TASKS / "reach.yaml", MALFORMED / "unknown-top-key.yaml"
    res = run_cli("validate", "--json", str(good), str(bad))
    assert res.code == 2
    d = json.loads(res.out)
    assert d["ok"] is False and d["exit_code"] == 2
    first, second = d["files"]
    assert first == {"file": str(good), "kind": "task", "ok": True, "exit_code": 0, "diagnostics": [],
                     "summary": {"task": "reach", "arms": ["right"], "constraints": 0, "knots": 201, "planned": True}}
    assert second["ok"] is False and second["exit_code"] == 2 and second["summary"] is None
    diag = second["diagnostics"][0]
    assert diag["file"] == str(bad) and diag["line"] >= 1 and diag["column"] >= 1 and diag["hint"]
    ok = run_cli("validate", "--json", "--no-plan", str(TASKS / "fondue.yaml"))
    assert ok.code == 0
    recipe = json.loads(ok.out)["files"][0]
    assert recipe["kind"] == "recipe" and recipe["summary"]["motions_planned"] == 0
    assert recipe["summary"]["steps"] > 5


def test_every_key_of_the_json_output_is_described(run_cli):
    doc = (ROOT / "docs" / "json-output.md").read_text(encoding="utf-8")
    spans = " ".join(re.findall(r"`([^`]+)`", doc))
    keys: set[str] = set()
    plan = json.loads(run_cli("plan", "--json", str(TASKS / "reach.yaml")).out)
    keys |= set(plan) | set(plan["arms"]["right"])
    validate = json.loads(run_cli("validate", "--json", str(TASKS / "reach.yaml"),
                                  str(MALFORMED / "wrong-type.yaml")).out)
    keys |= set(validate) | set(validate["files"][0]) | set(validate["files"][0]["summary"])
    keys |= set(validate["files"][1]["diagnostics"][0])
    keys |= set(json.loads(run_cli("validate", "--json", "--no-plan", str(TASKS / "fondue.yaml")).out)
                ["files"][0]["summary"])
    missing = sorted(k for k in keys if not re.search(rf"(^|[^a-z0-9_]){re.escape(k)}([^a-z0-9_]|$)", spans))
    assert missing == []


# -- completion -----------------------------------------------------------------------------

def test_completion_is_documented_for_bash_zsh_and_fish():
    table = _section(README, "Shell completion").replace("\\|", "|")
    for shell, (line, rc) in COMPLETION.items():
        assert f"| {shell} | `{rc}` | `{line}` |" in table


@pytest.mark.parametrize("shell", ["bash", "zsh", "fish"])
def test_the_documented_completion_scripts_are_made(shell):
    env = {**os.environ, "PYTHONPATH": str(ROOT), "_FONDUE_COMPLETE": f"{shell}_source"}
    out = subprocess.run([sys.executable, "-m", "fondue_cli"], env=env, capture_output=True, text=True, timeout=60)
    assert out.returncode == 0 and "_FONDUE_COMPLETE" in out.stdout and "fondue" in out.stdout


def test_completion_completes_commands_and_options():
    def complete(words: str) -> list[str]:
        env = {**os.environ, "PYTHONPATH": str(ROOT), "_FONDUE_COMPLETE": "bash_complete",
               "COMP_WORDS": words, "COMP_CWORD": str(len(words.split()) - 1)}
        out = subprocess.run([sys.executable, "-m", "fondue_cli"], env=env, capture_output=True, text=True,
                             timeout=60)
        return [line.split(",", 1)[1] for line in out.stdout.splitlines()]

    assert complete("fondue pl") == ["plan"]
    assert "--json" in complete("fondue plan --j")
    assert complete("fondue run x.yaml --controller o") == ["osc"]


# -- package metadata -----------------------------------------------------------------------

def test_the_package_metadata_is_complete():
    project = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["project"]
    assert project["authors"] and project["maintainers"]
    assert len(project["keywords"]) >= 5
    classifiers = project["classifiers"]
    assert "Typing :: Typed" in classifiers and "Programming Language :: Python :: 3.11" in classifiers
    assert any(c.startswith("Development Status :: ") for c in classifiers)
    assert project["requires-python"] == ">=3.11" and project["license"]
    package_data = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["tool"]["setuptools"]
    assert "py.typed" in package_data["package-data"]["*"]
    assert (ROOT / "fondue_cli" / "py.typed").exists()


# -- Rerun's analytics banner ---------------------------------------------------------------

BANNER = "Welcome to Rerun!"


@pytest.fixture
def fresh_home(tmp_path, monkeypatch):
    """A computer where Rerun never ran: an empty home and config, no CI, no display."""
    home = tmp_path / "home"
    home.mkdir()
    for key, value in {"HOME": home, "XDG_CONFIG_HOME": home / ".config", "XDG_DATA_HOME": home / ".local"}.items():
        monkeypatch.setenv(key, str(value))
    for key in ("CI", "FORCE_RERUN_ANALYTICS", "DISPLAY", "WAYLAND_DISPLAY"):
        monkeypatch.delenv(key, raising=False)
    return home


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _rerun_viewer(env: dict[str, str]) -> subprocess.CompletedProcess:
    """The real Rerun viewer, started as fondue starts it, on a computer without a display
    (it prints what it prints at its start, then exits)."""
    exe = shutil.which("rerun")
    assert exe is not None, "the rerun CLI (rerun-sdk) is needed"
    return subprocess.run([exe, "--bind", "127.0.0.1", "--port", str(_free_port()), "--hide-welcome-screen"],
                          env=env, capture_output=True, text=True, timeout=60, stdin=subprocess.DEVNULL)


def test_rerun_prints_its_banner_on_a_fresh_computer_and_not_with_fondues_environment(fresh_home):
    from fondue_cli.quiet import rerun_environment

    plain = _rerun_viewer(dict(os.environ))  # the test can see the banner when it is there
    assert BANNER in plain.stderr
    config = fresh_home / ".config" / "rerun" / "analytics.json"
    assert json.loads(config.read_text())["analytics_enabled"] is True  # Rerun's first run turned them on
    shutil.rmtree(fresh_home / ".config")
    quiet = _rerun_viewer(rerun_environment())
    assert BANNER not in quiet.stderr + quiet.stdout
    assert not config.exists()  # no config written: the user's choice stays theirs
    assert rerun_environment({"FORCE_RERUN_ANALYTICS": "1", "CI": "true"}) == {"CI": "true"}


def test_fondue_log_view_prints_no_banner(fresh_home, run_cli, tmp_path):
    log, rrd = tmp_path / "reach.mcap", tmp_path / "reach.rrd"
    assert run_cli("plan", str(TASKS / "reach.yaml"), "-o", str(log)).code == 0
    code = ("import sys\nfrom fondue_cli.cli import main\nmain(sys.argv[1:])\n")
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    out = subprocess.run([sys.executable, "-c", code, "log", "view", str(log), "--rrd", str(rrd)], env=env,
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    assert BANNER not in out.stdout + out.stderr and rrd.exists()
    assert out.stdout.startswith(f"wrote {rrd}")
    assert not (fresh_home / ".config" / "rerun").exists()


def test_the_viewer_fondue_starts_gets_the_quiet_environment(fresh_home):
    """start_viewer on a computer without a display: the viewer exits, and its last words are
    its error, not the banner; no analytics config is written."""
    from fondue_cli.errors import FondueError
    from fondue_cli.logs.viewer import start_viewer

    exe = shutil.which("rerun")
    assert exe is not None
    try:
        viewer = start_viewer(exe, "x.mcap", port=_free_port(), timeout=30)
    except FondueError as err:
        assert BANNER not in str(err) and "Happy Rerunning" not in str(err)
    else:  # its port opened before it found no display: stop the process it started
        if viewer.pid is not None:
            try:
                os.kill(viewer.pid, 9)
            except ProcessLookupError:
                pass
    assert not (fresh_home / ".config" / "rerun").exists()
