"""The sweep report (docs/run-report.md, "fondue sweep --report"): JSON, a CSV beside it, resumable.

The report is rewritten after every finished rollout, atomically
(:func:`fondue_cli.output.atomic.write_text`), so that it is never half written and always says how
far the sweep got. It begins with the sweep's *definition* — the recipe (its name, file and
the SHA-256 of its text and its scene's), the perturbations with their ranges, the fidelity,
the controller and the first seed — and a sweep given an existing report (``--resume``)
resumes it when the definitions agree: its finished rollouts are kept and only the missing seeds are run (a
report that differs is refused, with what differs).
"""

from __future__ import annotations

import csv
import hashlib
import json
import shlex
from pathlib import Path
from typing import Any

from fondue_cli.errors import FondueError
from fondue_cli.output.atomic import write_text
from fondue_cli.sweep import stats
from fondue_cli.task.perturbations import Distribution, unit_of
from fondue_cli.task.recipe import Recipe

DEFINITION = ("recipe", "recipe_sha256", "perturbations", "fidelity", "controller", "seed", "hidden")
FIRST_COLUMNS = ("seed", "outcome", "ok", "unreachable", "reachable", "step", "path", "reason", "wall_s", "sim_s",
                 "layout_attempts", "worker")


def recipe_digest(recipe: Recipe) -> str:
    """SHA-256 of the recipe's text and its scene file's (what a rollout depends on)."""
    h = hashlib.sha256(recipe.text.encode())
    scene = Path(recipe.scene.file)
    if scene.is_file() and str(scene) != recipe.file:
        h.update(scene.read_bytes())
    return h.hexdigest()


def definition(recipe: Recipe, space: dict[str, Distribution], fidelity: str, controller: str | None,
               seed: int, vary: tuple[str, ...] = (), hidden: bool = False) -> dict[str, Any]:
    """What identifies a sweep (a resumed one must agree on every key of :data:`DEFINITION`)."""
    return {
        "fondue": 1,
        "recipe": recipe.name,
        "recipe_file": recipe.file,
        "recipe_sha256": recipe_digest(recipe),
        "fidelity": fidelity,
        "controller": controller,
        "seed": seed,
        "vary": list(vary),
        "hidden": bool(hidden),
        "perturbations": {name: {**d.describe(), "unit": unit_of(name)} for name, d in space.items()},
    }


def replay_command(defn: dict[str, Any], seed: int) -> str:
    """The command that replays rollout ``seed`` exactly."""
    words = ["fondue", "run", defn["recipe_file"], "--perturb-seed", str(seed)]
    if defn["fidelity"] != "physics":
        words += ["--fidelity", defn["fidelity"]]
    if defn["controller"]:
        words += ["--controller", defn["controller"]]
    if defn.get("hidden"):
        words += ["--hidden"]
    for v in defn.get("vary", []):
        words += ["--vary", v]
    return " ".join(shlex.quote(w) for w in words)


def build(defn: dict[str, Any], rows: list[dict[str, Any]], requested: int, session: dict[str, Any]) -> dict:
    """The report of the rollouts ``rows`` (any order) of a sweep of ``requested`` rollouts."""
    rows = sorted(rows, key=lambda r: r["seed"])
    count = {o: sum(r["outcome"] == o for r in rows) for o in ("ok", "failed", "unreachable", "rejected",
                                                                "error", "lost")}
    reachable = count["ok"] + count["failed"] + count["error"]
    drawn = reachable + count["unreachable"]
    failures = stats.groups(rows, ("failed", "error"))
    unreachable = stats.groups(rows, ("unreachable",))
    for g in failures + unreachable:
        g["replay"] = replay_command(defn, g["example"]["seed"])
    wall = sum(r["wall_s"] for r in rows)
    finished = {r["seed"] for r in rows if r["outcome"] != "lost"}
    return {
        **defn,
        "perturb": requested,
        "done": len(rows) - count["lost"],
        "complete": finished >= set(range(defn["seed"], defn["seed"] + requested)),
        "succeeded": count["ok"],
        "failed": count["failed"],
        "errors": count["error"],
        "unreachable": count["unreachable"],
        "rejected": count["rejected"],
        "lost": count["lost"],
        "reachable": reachable,
        "success_rate": count["ok"] / reachable if reachable else None,
        "success_interval": list(stats.wilson(count["ok"], reachable)),
        "success_rate_all": count["ok"] / drawn if drawn else None,
        "success_interval_all": list(stats.wilson(count["ok"], drawn)),
        "failures": failures,
        "unreachable_groups": unreachable,
        "rejections": stats.groups(rows, ("rejected",)),
        "layout_redraws": sum(r.get("layout_attempts", 1) - 1 for r in rows),
        "rollout_wall_s": wall,
        "session": session,
        "rollouts": rows,
    }


def write(report: dict[str, Any], json_path: str | Path | None, csv_path: str | Path | None) -> None:
    if json_path:
        write_text(json_path, json.dumps(report, indent=1) + "\n")
    if csv_path:
        write_text(csv_path, to_csv(report["rollouts"]))


def to_csv(rows: list[dict[str, Any]]) -> str:
    """One line per rollout: :data:`FIRST_COLUMNS`, then every drawn value (sorted by name)."""
    import io

    names = sorted({n for r in rows for n in r.get("values", {})})
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(list(FIRST_COLUMNS) + names)
    for r in rows:
        w.writerow([_cell(r.get(c)) for c in FIRST_COLUMNS] + [_cell(r.get("values", {}).get(n)) for n in names])
    return buf.getvalue()


def _cell(v: Any) -> str:
    if v is None:
        return ""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return f"{v:.6g}"
    return str(v)


def csv_path_for(json_path: str | Path) -> Path:
    """The CSV beside a report: ``sweep.json`` -> ``sweep.csv``."""
    p = Path(json_path)
    return p.with_suffix(".csv") if p.suffix == ".json" else p.with_name(p.name + ".csv")


def previous_rows(path: str | Path, defn: dict[str, Any]) -> list[dict[str, Any]]:
    """The finished rollouts of an existing report of the same sweep ([] if there is none).

    Raises FondueError when ``path`` holds something else, or another sweep's report."""
    path = Path(path)
    if not path.exists():
        return []
    try:
        old = json.loads(path.read_text(encoding="utf-8"))
        rows = old["rollouts"]
    except (OSError, ValueError, KeyError, TypeError) as err:
        raise FondueError(f"--resume {path}: not a sweep report ({err})",
                          exit_code=2) from None
    differ = [k for k in DEFINITION if old.get(k) != defn.get(k)]
    if differ:
        raise FondueError(f"--resume {path} is the report of another sweep (its {', '.join(differ)} "
                          "differ from this one's): run the sweep it describes, or start a new one with "
                          "another --report", exit_code=2)
    return [r for r in rows if r.get("outcome") != "lost"]
