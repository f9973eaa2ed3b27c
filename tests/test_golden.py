"""Golden files: every example task plans to the stored plan (tests/golden/, knot resolution).

Tolerance: 1e-8 in the quantity's units (m, m/s, m/s^2, quaternion components) — the plans
are exact optima (polished KKT solutions) reproducible to ~1e-12, so anything above 1e-8 is
a change of the plan, not noise; the joints at the knots to 1e-6 rad. Regenerate with
`python tests/golden/update.py`.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from fondue_cli.output.planfile import plan_dict
from fondue_cli.planning.plan import plan_task
from fondue_cli.task.load import load_task
from fondue_cli.task.recipe import is_recipe

ROOT = Path(__file__).resolve().parents[1]
TASKS = sorted(p for p in (ROOT / "tasks").glob("*.yaml") if not is_recipe(p))
TOLERANCE = 1e-8
JOINT_TOLERANCE = 1e-6  # rad: the joints are an SQP's iterate (converged to 1e-3), reproducible to ~1e-12
QUANTITIES = ("t", "position", "velocity", "acceleration", "orientation", "angular_velocity")


def mismatches(name: str, got: dict, want: dict) -> list[str]:
    out = []
    for key in ("dt", "duration", "system", "knot_dt", "task"):
        if got[key] != want[key]:
            out.append(f"task {name}: {key} is {got[key]!r}, stored {want[key]!r}")
    if set(got["arms"]) != set(want["arms"]):
        out.append(f"task {name}: arms {sorted(got['arms'])}, stored {sorted(want['arms'])}")
        return out
    for arm in want["arms"]:
        t = np.array(want["arms"][arm]["t"])
        for q in QUANTITIES:
            a, b = np.array(got["arms"][arm][q]), np.array(want["arms"][arm][q])
            if a.shape != b.shape:
                out.append(f"task {name}, arm {arm}, {q}: shape {a.shape}, stored {b.shape}")
                continue
            diff = np.abs(a - b)
            if diff.size and diff.max() > TOLERANCE:
                idx = np.unravel_index(int(np.argmax(diff)), diff.shape)
                k = idx[0]
                comp = f" component {idx[1]}" if len(idx) > 1 else ""
                out.append(
                    f"task {name}, arm {arm}, {q} at knot {k} (t = {t[k]:.3f} s){comp}: "
                    f"got {a[idx]:.12g}, stored {b[idx]:.12g} (diff {diff[idx]:.2e} > {TOLERANCE:g})"
                )
    for arm in want["arms"]:  # the joint trajectory: an SQP's answer, stored to JOINT_TOLERANCE
        gj, wj = got["arms"][arm].get("joints"), want["arms"][arm].get("joints")
        if (gj is None) != (wj is None):
            out.append(f"task {name}, arm {arm}: joints {'missing' if gj is None else 'not stored'}")
            continue
        if gj is None:
            continue
        a, b = np.array(gj["q"]), np.array(wj["q"])
        if a.shape != b.shape:
            out.append(f"task {name}, arm {arm}, joints: shape {a.shape}, stored {b.shape}")
            continue
        diff = np.abs(a - b)
        if diff.size and diff.max() > JOINT_TOLERANCE:
            k, j = np.unravel_index(int(np.argmax(diff)), diff.shape)
            out.append(f"task {name}, arm {arm}, joint {j + 1} at knot {k}: got {a[k, j]:.9g}, stored "
                       f"{b[k, j]:.9g} (diff {diff[k, j]:.2e} > {JOINT_TOLERANCE:g} rad)")
    if len(got["constraints"]) != len(want["constraints"]):
        out.append(f"task {name}: {len(got['constraints'])} constraints, stored {len(want['constraints'])}")
    for c, s in zip(got["constraints"], want["constraints"]):
        if (c["index"], c["type"], c["satisfied"]) != (s["index"], s["type"], s["satisfied"]):
            out.append(f"task {name}, constraint {s['index']}: {c['type']}/{c['satisfied']}, "
                       f"stored {s['type']}/{s['satisfied']}")
    return out


@pytest.mark.parametrize("task_file", TASKS, ids=lambda p: p.stem)
def test_plan_matches_golden(task_file):
    golden = ROOT / "tests" / "golden" / f"{task_file.stem}.json"
    assert golden.exists(), f"no golden plan for {task_file.name}: run python tests/golden/update.py"
    plan = plan_task(load_task(task_file))
    problems = mismatches(task_file.stem, plan_dict(plan, knots=True), json.loads(golden.read_text()))
    assert not problems, "golden mismatch:\n  " + "\n  ".join(problems)


def test_every_golden_file_has_its_task():
    names = {p.stem for p in TASKS}
    orphans = [g.name for g in (ROOT / "tests" / "golden").glob("*.json") if g.stem not in names]
    assert not orphans


def test_mismatch_report_names_task_arm_quantity_knot_and_size():
    task = load_task(ROOT / "tasks" / "reach.yaml")
    want = plan_dict(plan_task(task), knots=True)
    got = json.loads(json.dumps(want))
    got["arms"]["right"]["position"][57][1] += 1e-6
    (msg,) = mismatches("reach", got, want)
    assert "task reach, arm right, position at knot 57 (t = 0.570 s) component 1" in msg
    assert "diff 1.00e-06" in msg
