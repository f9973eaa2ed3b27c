"""The sweep's statistics and report: the Wilson interval, the failure groups, the files."""

from __future__ import annotations

import csv
import io
import json

import pytest
from sweep_recipes import short_recipe

from fondue_cli.errors import FondueError
from fondue_cli.sweep import report as rp
from fondue_cli.sweep import stats
from fondue_cli.task.perturbations import space
from fondue_cli.task.recipe import load_recipe


@pytest.mark.parametrize(("s", "n", "low", "high"), [
    (0, 10, 0.0, 0.2775),  # Wilson's interval of 0 of 10: not the empty [0, 0] of the normal one
    (8, 10, 0.4902, 0.9433),
    (20, 20, 0.8389, 1.0),
    (190, 200, 0.9104, 0.9726),  # by hand: centre 0.94152, half-width 0.03110
    (0, 0, 0.0, 1.0),
])
def test_the_wilson_interval(s, n, low, high):
    lo, hi = stats.wilson(s, n)
    assert lo == pytest.approx(low, abs=1e-4) and hi == pytest.approx(high, abs=1e-4)


def test_the_interval_narrows_as_the_rollouts_add_up():
    intervals = [stats.wilson(19 * k, 20 * k) for k in (1, 5, 20, 80)]
    widths = [hi - lo for lo, hi in intervals]
    assert widths == sorted(widths, reverse=True)
    assert widths[-1] < 0.025  # 1520 of 1600: the rate within about ±1 %


def _row(seed: int, outcome: str, step: str | None = None, reason: str | None = None) -> dict:
    return {"seed": seed, "outcome": outcome, "ok": outcome == "ok", "unreachable": outcome == "unreachable",
            "step": step, "path": "1" if step else None, "reason": reason, "values": {"caquelon.yaw": seed * 1.5},
            "wall_s": 2.0, "sim_s": 10.0, "layout_attempts": 1 + seed % 2, "worker": "host:1"}


@pytest.fixture(scope="module")
def defn(tmp_path_factory):
    recipe = load_recipe(short_recipe(tmp_path_factory.mktemp("report")))
    return rp.definition(recipe, space(recipe.sweep, recipe.scene), "physics", None, 0, ("yaw=off",))


def test_the_report_counts_both_ways_and_groups_the_failures(defn):
    missed = "the hand closed {} cm and {} degrees from wine_bottle.grasp: the object is not where the grasp expects it"
    rows = ([_row(s, "ok") for s in range(12)]
            + [_row(12, "failed", "grasp the bottle", missed.format(2.3, 17)),
               _row(15, "failed", "grasp the bottle", missed.format(1.1, 40)),
               _row(13, "failed", "pour the wine", "'wine_bottle.wine_ml <= 1' did not hold within 30 s"),
               _row(14, "unreachable", "reach the cheese", "arm 'left' cannot reach its goal pose: 0.98 m"),
               _row(16, "rejected", None, "no sensible kitchen"),
               _row(17, "error", "lift", "ValueError: bad"),
               _row(18, "lost", None, "the worker died")])
    r = rp.build(defn, rows, 20, {"mode": "serial"})
    assert (r["succeeded"], r["failed"], r["errors"], r["unreachable"], r["rejected"], r["lost"]) == (12, 3, 1, 1, 1, 1)
    assert r["reachable"] == 16 and r["done"] == 18 and not r["complete"]
    assert r["success_rate"] == pytest.approx(12 / 16)
    assert r["success_rate_all"] == pytest.approx(12 / 17)  # the unreachable draw counted as a failure
    assert r["success_interval"] == list(stats.wilson(12, 16))
    first = r["failures"][0]
    assert (first["step"], first["count"], first["seeds"]) == ("grasp the bottle", 2, [12, 15])
    assert "closed # cm and # degrees" in first["reason"] and "2.3 cm" in first["example"]["reason"]
    assert first["replay"] == "fondue run " + defn["recipe_file"] + " --perturb-seed 12 --vary yaw=off"
    assert [g["count"] for g in r["failures"]] == [2, 1, 1]
    assert r["unreachable_groups"][0]["replay"].endswith("--perturb-seed 14 --vary yaw=off")
    assert [x["seed"] for x in r["rollouts"]] == sorted(x["seed"] for x in rows)
    assert r["layout_redraws"] == sum(s % 2 for s in range(19))
    json.dumps(r)


def test_the_files_are_written_whole_and_the_csv_has_a_line_per_rollout(defn, tmp_path):
    rows = [_row(s, "ok") for s in range(3)] + [_row(3, "failed", "lift", 'a "quoted", reason')]
    report = rp.build(defn, rows, 4, {})
    path = tmp_path / "sweep.json"
    rp.write(report, path, rp.csv_path_for(path))
    assert json.loads(path.read_text())["done"] == 4
    assert sorted(p.name for p in tmp_path.iterdir()) == ["sweep.csv", "sweep.json"]  # no temporary left
    lines = list(csv.DictReader(io.StringIO((tmp_path / "sweep.csv").read_text())))
    assert [int(x["seed"]) for x in lines] == [0, 1, 2, 3]
    assert lines[3]["reason"] == 'a "quoted", reason' and lines[3]["ok"] == "false"
    assert float(lines[2]["caquelon.yaw"]) == pytest.approx(3.0)


def test_a_report_of_another_sweep_is_not_resumed(defn, tmp_path):
    path = tmp_path / "sweep.json"
    rows = [_row(0, "ok"), _row(1, "lost")]
    rp.write(rp.build(defn, rows, 2, {}), path, None)
    assert [r["seed"] for r in rp.previous_rows(path, defn)] == [0]  # a lost rollout runs again
    other = dict(defn, fidelity="kinematic")
    with pytest.raises(FondueError, match="another sweep .*fidelity differ"):
        rp.previous_rows(path, other)
    path.write_text("not json")
    with pytest.raises(FondueError, match="not a sweep report"):
        rp.previous_rows(path, defn)


def test_every_key_of_the_sweep_report_is_described(defn, tmp_path):
    from test_docs import ROOT, _documented

    rows = [_row(0, "ok"), _row(1, "failed", "lift", "no"), _row(2, "unreachable", "reach", "far"),
            _row(3, "rejected", None, "no kitchen")]
    rows[0]["fidelity"], rows[0]["node"] = "physics", "abc"
    session = {"mode": "ray", "address": "local", "max_retries": 3, "nodes": 1, "cpus": 2, "start_s": 1.0,
               "started": "now", "wall_s": 1.0, "rollouts": 4, "rollouts_per_minute": 240.0}
    r = rp.build(defn, rows, 4, session)
    r["csv"], r["plot"] = "sweep.csv", "sweep.png"
    keys = set(r) | set(r["session"]) | {k for row in r["rollouts"] for k in row}
    keys |= {k for g in r["failures"] + r["unreachable_groups"] + r["rejections"] for k in g}
    keys |= {k for spec in r["perturbations"].values() for k in spec} | set(rp.FIRST_COLUMNS)
    assert {"success_interval", "replay", "example", "unit", "uniform", "layout_attempts", "node"} <= keys
    doc = (ROOT / "docs" / "run-report.md").read_text(encoding="utf-8")
    section = tmp_path / "sweep.md"
    section.write_text(doc[doc.index("## `fondue sweep --report`"):])
    assert _documented(section, keys - {"fondue"}) == []
