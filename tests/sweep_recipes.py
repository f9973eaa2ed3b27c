"""Short recipes in the FondueBot's kitchen for the sweep's tests: a rollout takes seconds
(two one-second motions and a short wait), where the whole FondueBot takes minutes."""

from __future__ import annotations

from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SCENE = ROOT / "tasks" / "scenes" / "fonduebot.yaml"


def short_recipe(folder: Path, sweep: str = "", name: str = "short", cheese_x: float = 0.0) -> Path:
    """A recipe: the right hand above the bottle, the left above the cheese (``cheese_x`` m
    beyond it), the pot warmed by 3 degrees C; ``sweep`` is its `sweep:` section (YAML lines)."""
    path = folder / f"{name}.yaml"
    path.write_text(f"""fondue: 1
recipe: {name}
parameters: {{persons: 2}}
scene: {SCENE}
planner: {{knot_dt: 0.01}}
tracking: {{controller: osc}}
{sweep}
steps:
  - name: above the bottle
    move:
      duration: 1.0
      arms: {{right: {{goal: {{relative_to: wine_bottle, position: [0, 0, 0.25]}}}}}}
  - name: above the cheese
    move:
      duration: 1.0
      arms: {{left: {{goal: {{relative_to: cheese_pack, position: [{cheese_x}, 0, 0.2]}}}}}}
  - name: warm up a little
    wait: {{until: "pot_temperature >= 23", timeout: 60}}
""")
    return path
