"""Regenerate the golden plans: `python tests/golden/update.py` (from the repository root).

Each task in tasks/ is planned and written at knot resolution as
`fondue plan tasks/NAME.yaml --knots -o tests/golden/NAME.json` would write it, with the
solver's timings set to 0 so that a golden file changes only when the plan changes, and
indented so that its diffs can be read. Review the diff before committing.
"""

from __future__ import annotations

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def main() -> None:
    sys.path.insert(0, str(ROOT))
    import json

    from fondue_cli.errors import FondueError
    from fondue_cli.output.planfile import plan_dict
    from fondue_cli.planning.plan import plan_task
    from fondue_cli.task.load import load_task
    from fondue_cli.task.recipe import is_recipe

    for task_file in sorted(p for p in (ROOT / "tasks").glob("*.yaml") if not is_recipe(p)):
        task = load_task(task_file)
        try:
            plan = plan_task(task)
        except FondueError as err:  # a task that cannot be planned (yet) has no golden plan
            print(f"skip  {task_file.name}: {err}")
            continue
        out = ROOT / "tests" / "golden" / f"{task_file.stem}.json"
        data = plan_dict(plan, knots=True)
        for key in ("seconds", "build_seconds"):
            data["solver"][key] = 0.0
        out.write_text(json.dumps(data, indent=1) + "\n")
        print(f"wrote {out.relative_to(ROOT)}")


if __name__ == "__main__":
    main()
