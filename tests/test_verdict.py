"""Infeasible means infeasible everywhere (issue 15, item 2): `validate`, `plan` and `run` share
one verdict, and a refused command leaves no output file."""

from __future__ import annotations

import pytest

from fondue_cli.errors import FondueError
from fondue_cli.output.atomic import atomic_path, staged, write_text
from tests.conftest import TASKS

#: via-table.yaml with its goal 5 cm below its whole-motion halfspace: Clarabel stops with
#: almost_solved and an answer 0.58 m below the table; `plan` used to print a 36 km path,
#: write the plan file and exit 3, `validate` said ok and `run` tracked it.
BELOW = (TASKS / "via-table.yaml").read_text().replace("goal: {position: [0.45, -0.30, 0.10]}",
                                                         "goal: {position: [0.45, -0.30, 0.02]}")


def _errors(text: str) -> list[str]:
    return [ln for ln in text.splitlines() if ": error: " in ln]


def test_validate_plan_and_run_refuse_the_same_infeasible_task(tmp_path, run_cli):
    task = tmp_path / "below.yaml"
    task.write_text(BELOW)
    outputs = {name: tmp_path / name for name in ("plan.json", "plan.png", "plan.mcap", "run.mcap",
                                                  "run.json", "run.png", "run.npz")}
    validate = run_cli("validate", str(task))
    plan = run_cli("plan", str(task), "-o", str(outputs["plan.json"]), "--plot", str(outputs["plan.png"]))
    plan_log = run_cli("plan", str(task), "-o", str(outputs["plan.mcap"]))
    run = run_cli("run", str(task), "--log", str(outputs["run.mcap"]), "--report", str(outputs["run.json"]),
                  "--plot", str(outputs["run.png"]))
    run_npz = run_cli("run", str(task), "--log", str(outputs["run.npz"]))
    for res in (validate, plan, plan_log, run, run_npz):
        assert res.code == 3, res.err
        assert "internal error" not in res.err
    verdict = _errors(plan.err)
    assert verdict and any(f"{task}:19:5: error: " in ln and "halfspace" in ln for ln in verdict), plan.err
    assert _errors(validate.err) == verdict  # one verdict, word for word
    assert _errors(run.err) == verdict
    assert "path" not in run.out and "tracked" not in run.out  # nothing moved
    assert sorted(p.name for p in tmp_path.iterdir()) == ["below.yaml"]  # no output file, no temporary


def test_validate_exits_3_for_an_infeasible_task_and_2_for_a_malformed_one(tmp_path, run_cli):
    """The docs say 3 for infeasible; validate said 2."""
    infeasible = TASKS.parent / "tests" / "malformed" / "contradiction.yaml"
    assert run_cli("validate", str(infeasible)).code == 3
    malformed = tmp_path / "bad.yaml"
    malformed.write_text("fondue: 1\nduration: x\narms: {right: {goal: home}}\n")
    assert run_cli("validate", str(malformed)).code == 2
    assert run_cli("validate", str(infeasible), str(malformed)).code == 2  # malformed first


def test_a_good_plan_writes_its_files_and_only_them(tmp_path, run_cli):
    res = run_cli("plan", str(TASKS / "reach.yaml"), "-o", str(tmp_path / "p.json"), "--plot",
                  str(tmp_path / "p.png"))
    assert res.code == 0, res.err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["p.json", "p.png"]
    assert (tmp_path / "p.png").read_bytes()[:4] == b"\x89PNG"


def test_staged_outputs_appear_together_or_not_at_all(tmp_path):
    good = tmp_path / "good.json"
    good.write_text("old")
    with pytest.raises(RuntimeError), staged() as out:
        out.path(good).write_text("new")
        out.path(tmp_path / "b.txt").write_text("b")
        raise RuntimeError("the command failed after writing")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["good.json"]
    assert good.read_text() == "old"  # never replaced by a partial one
    with staged() as out:
        out.path(good).write_text("new")
        out.path(tmp_path / "b.txt").write_text("b")
    assert good.read_text() == "new" and (tmp_path / "b.txt").read_text() == "b"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["b.txt", "good.json"]


def test_the_temporary_name_keeps_the_extension(tmp_path):
    with atomic_path(tmp_path / "figure.png") as tmp:
        assert tmp.suffix == ".png" and tmp.parent == tmp_path and tmp.name != "figure.png"
        tmp.write_bytes(b"x")
    assert (tmp_path / "figure.png").read_bytes() == b"x"


def test_a_missing_folder_is_a_user_error_naming_the_output(tmp_path, run_cli):
    with pytest.raises(FondueError) as err:
        write_text(tmp_path / "nope" / "r.json", "{}")
    assert err.value.exit_code == 1 and f"cannot write {tmp_path / 'nope' / 'r.json'}" in str(err.value)
    res = run_cli("plan", str(TASKS / "reach.yaml"), "-o", str(tmp_path / "nope" / "p.json"))
    assert res.code == 1 and "cannot write" in res.err and "internal error" not in res.err
