"""Progress of long commands (issue 14, item 4): a recipe's steps as "step i/N" with the
kitchen and elapsed time, wait bars towards the condition (not the timeout), a repeat
summarised by rounds, the sweep's successes and remaining time; plain lines when not on a
terminal (no carriage returns, no escape codes)."""

from __future__ import annotations

import io

import pytest

from fondue_cli.commands.progress import RecipeProgress, SweepProgress, console
from fondue_cli.recipe.progress import Gauge, Progress, fraction
from fondue_cli.task import expressions as ex
from tests.conftest import TASKS

SCENE = TASKS / "scenes" / "fonduebot.yaml"


def test_a_wait_bar_measures_the_way_from_where_the_wait_started_to_the_target():
    g = Gauge(ex.parse("pot_temperature >= 73", "condition"))
    g.start({"pot_temperature": 20.0})
    assert g.quantity == "pot_temperature"
    assert g.read({"pot_temperature": 46.5}) == (0.5, 46.5, 73.0)
    assert g.read({"pot_temperature": 19.0})[0] == 0.0  # cooler than at the start: nothing done
    assert g.read({"pot_temperature": 73.0})[0] == 1.0
    falling = Gauge(ex.parse("wine_bottle.wine_ml <= 1", "condition"))
    falling.start({"wine_bottle.wine_ml": 141.0})
    assert falling.read({"wine_bottle.wine_ml": 71.0})[0] == pytest.approx(0.5)
    both = Gauge(ex.parse("a >= 1 and b >= 2", "condition"))  # no single ordering: no fraction
    both.start({"a": 0.0, "b": 0.0})
    assert both.read({"a": 0.5, "b": 1.0}) == (None, None, None)
    assert fraction(5.0, 5.0, 5.0) == 1.0


def _plain():
    buf = io.StringIO()
    out = console(buf)
    assert not out.is_terminal
    return buf, out


def test_plain_lines_summarise_a_repeat_by_rounds_and_show_the_timeout_apart():
    buf, out = _plain()
    clock = iter(range(0, 1000, 7))
    p = RecipeProgress(out, wall=lambda: float(next(clock)))
    with p:
        p(Progress("step", 25, 32, "24", "stir", 258.0))
        for r in range(1, 13):  # the pot from 58 to 73 °C over 15 rounds
            p(Progress("round", 25, 32, "24", "stir", 258.0 + 4 * r, rounds=r, fraction=r / 15,
                       value=58 + r, target=73.0, quantity="pot_temperature", waited_s=4.0 * r, timeout_s=900))
        p(Progress("fail", 25, 32, "24.2", "move 24.2", 310.0, reason="a collision"))
    lines = buf.getvalue().splitlines()
    assert lines[0] == "step 25/32 stir  [kitchen 258.0 s, elapsed 0:07]"
    rounds = [ln for ln in lines if "round" in ln]
    assert 1 <= len(rounds) <= 5  # one per quarter of the way, not one per sub-step
    assert rounds[-1] == ("    stir: [################----]  80 %, round 12 of ~15, pot_temperature 70 of 73, "
                          "48 s of 900 s timeout")
    assert lines[-1] == "    failed: 24.2 move 24.2: a collision"
    assert "\r" not in buf.getvalue() and "\x1b" not in buf.getvalue()


def test_the_sweep_reports_successes_and_the_remaining_time():
    buf, out = _plain()
    now = [0.0]
    s = SweepProgress(3, out, wall=lambda: now[0])
    with s:
        s.run_started(7, "the scene as written")
        now[0] = 50.0
        s.step(Progress("done", 16, 32, "15", "half way", 200.0))
        assert s.remaining() == pytest.approx(50.0 * 2.5 / 0.5)  # the run under way counts by its steps
        now[0] = 100.0
        s.run_finished({"ok": True, "seed": 7, "perturbation": "the scene as written", "reason": None})
        s.run_started(8, "caquelon moved 2.0 cm")
    lines = buf.getvalue().splitlines()
    assert lines == ["run 1/3 seed 7: the scene as written",
                     "ok   seed 7: the scene as written  [1 of 1 ok, elapsed 1:40, 0.6 per min, ~3:20 left]",
                     "run 2/3 seed 8: caquelon moved 2.0 cm"]


def test_a_recipe_run_prints_each_step_and_its_waits_towards_their_condition(tmp_path, run_cli):
    path = tmp_path / "short.yaml"
    path.write_text(f"""fondue: 1
recipe: short
parameters: {{persons: 2}}
scene: {SCENE}
steps:
  - {{name: look, check: "elapsed_s >= 0"}}
  - name: warm a little
    wait: {{until: "pot_temperature >= 24", timeout: 600}}
  - name: open and close
    repeat:
      times: 3
      steps:
        - {{gripper: {{arm: right, close: {{width: 0.02}}}}}}
        - {{gripper: {{arm: right, open: true}}}}
""")
    res = run_cli("run", str(path))
    assert res.code == 0, res.err
    out = res.out
    assert "\r" not in out and "\x1b" not in out
    steps = [ln for ln in out.splitlines() if ln.startswith("step ")]
    assert [s.split("  [")[0] for s in steps] == ["step 1/3 look", "step 2/3 warm a little", "step 3/3 open and close"]
    assert "kitchen 0.0 s" in steps[1] and "elapsed 0:0" in steps[1]
    waits = [ln for ln in out.splitlines() if ln.startswith("    warm a little:")]
    assert 3 <= len(waits) <= 5 and "100 %" in waits[-1] and "of 24" in waits[-1]
    # the bar is the temperature's way (about 11 s of 600 s timeout at 100 %), not the timeout's
    assert waits[-1].endswith("s of 600 s timeout") and int(waits[-1].split(", ")[-1].split(" ")[0]) < 60
    rounds = [ln for ln in out.splitlines() if "round" in ln]
    assert rounds[-1].startswith("    open and close: [####################] 100 %, round 3/3")
    assert not any("gripper 2.0" in ln for ln in out.splitlines() if not ln.startswith("  ok"))


def test_the_final_report_summarises_a_repeat_by_sub_step():
    from fondue_cli.recipe.report import step_lines

    def row(path, name, ok=True, d=1.0, reason=None):
        return {"path": path, "name": name, "ok": ok, "duration_s": d, "attempts": 1, "reason": reason}

    steps = [row("23", "spatula into the pot", d=4.0)]
    steps += [row(f"24.{j}", f"move 24.{j}", d=1.1) for _ in range(30) for j in range(4)]
    steps += [row("24.2", "move 24.2", ok=False, reason="a collision"), row("24", "stir", ok=False, d=140.0)]
    lines = step_lines(steps)
    assert lines[0].split() == ["ok", "23", "spatula", "into", "the", "pot", "4.0", "s"]
    assert [ln.split()[1] for ln in lines[1:5]] == ["24.0", "24.1", "24.2", "24.3"]
    assert lines[1].endswith("33.0 s (30 times)")
    assert lines[5].startswith("  FAIL  24.2  move 24.2") and "a collision" in lines[5]
    assert lines[6].startswith("  FAIL    24  stir") and len(lines) == 7


def test_fondue_sweep_prints_a_line_per_run_with_the_successes_and_the_time_left(tmp_path, run_cli):
    path = tmp_path / "short.yaml"
    path.write_text(f"""fondue: 1
recipe: short
parameters: {{persons: 2}}
scene: {SCENE}
steps:
  - name: warm a little
    wait: {{until: "pot_temperature >= 22", timeout: 600}}
""")
    res = run_cli("sweep", str(path), "--perturb", "2", "--serial")
    assert res.code == 0, res.err
    lines = res.out.splitlines()
    assert lines[0] == "2 rollouts of 'short' (physics) in this process"
    assert lines[1].startswith("ok   seed 0: ok, ") and "[1 of 1 ok, elapsed 0:0" in lines[1]
    assert " per min, ~" in lines[1] and lines[1].endswith(" left]")
    assert lines[2].startswith("ok   seed 1: ok, ") and "[2 of 2 ok, elapsed " in lines[2]
    assert lines[2].endswith(", ~0:00 left]")  # nothing left after the last run
    assert lines[3].startswith("success rate 100.0 % (2 of 2 reachable rollouts; 95 % interval ")
    assert "\r" not in res.out
