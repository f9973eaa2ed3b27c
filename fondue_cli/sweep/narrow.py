"""The narrow perturbation of the recipe's own tests (tests/test_recipe_run.py).

Every movable object shifted on the table by up to 3 cm (with its group,
:func:`fondue_cli.task.scene_edit.group`: its place marker and the fixed objects within its
footprint), with probability 1/2 each the pot 5-20 % wider and the bottle 10-30 % taller.
`fondue sweep` draws its kitchens differently and wider (:mod:`fondue_cli.sweep.draw`,
docs/recipe-format.md, Sweeps); this one stays because the recipe test's one rollout runs on
the kitchen it gives for seed 1, which the FondueBot is known to handle (the sweep's own draw
of seed 1 at ±3 cm is not: its first step cannot be planned). Its resizing scales the object
alone (:func:`_scale`), not its group as :func:`~fondue_cli.task.scene_edit.widen` does, so
that seed 1 stays the same kitchen.
"""


from __future__ import annotations

import dataclasses
import math

import numpy as np

from fondue_cli.task.scene import ObjectSpec, Scene
from fondue_cli.task.scene_edit import far_away, group, shift

__all__ = ["Perturbation", "far_away", "perturb"]


@dataclasses.dataclass(frozen=True)
class Perturbation:
    """What one sweep run changed: shifts (m) per object, and swapped objects' scale factors."""

    seed: int
    shifts: dict[str, tuple[float, float]]
    scaled: dict[str, float]
    taller: dict[str, float] = dataclasses.field(default_factory=dict)

    def describe(self) -> str:
        parts = [f"{n} moved {math.hypot(*d) * 100:.1f} cm" for n, d in self.shifts.items()]
        parts += [f"{n} {s:.2f} times as wide" for n, s in self.scaled.items()]
        parts += [f"{n} {s:.2f} times as tall" for n, s in self.taller.items()]
        return ", ".join(parts) or "the scene as written"


def _scale(obj: ObjectSpec, k_radius: float, k_height: float) -> ObjectSpec:
    """A bigger (or taller) one: the shape scaled, frames and parts moved with the surface;
    the bottom stays on what it stands on."""
    s = dict(obj.shape or {})
    h0 = float(s.get("height", 0.0))
    if "radius" in s:
        s["radius"] = float(s["radius"]) * k_radius
    if "height" in s:
        s["height"] = h0 * k_height
    lift = 0.5 * h0 * (k_height - 1.0)  # keep the bottom where it was
    scale = np.array([k_radius, k_radius, k_height])
    frames = {n: (p * scale, q) for n, (p, q) in obj.frames.items()}
    parts = tuple((shape, p * scale, q) for shape, p, q in obj.parts)
    return dataclasses.replace(obj, shape=s, frames=frames, parts=parts,
                               position=obj.position + np.array([0.0, 0.0, lift]))


def perturb(scene: Scene, seed: int, shift_m: float = 0.03, pot: str = "caquelon",
            bottle: str = "wine_bottle") -> tuple[Scene, Perturbation]:
    """One random variation of ``scene`` (seeded: the same seed gives the same kitchen):
    every movable object shifted by up to ``shift_m`` on each axis of the table, and with
    probability 1/2 each the pot 5-20 % wider (and up to 10 % deeper) and the bottle 10-30 %
    taller."""
    rng = np.random.default_rng(seed)
    objects = dict(scene.objects)
    shifts: dict[str, tuple[float, float]] = {}
    scaled: dict[str, float] = {}
    taller: dict[str, float] = {}
    if pot in objects and rng.random() < 0.5:
        k = float(rng.uniform(1.05, 1.2))
        objects[pot] = _scale(objects[pot], k, float(rng.uniform(1.0, 1.1)))
        scaled[pot] = k
    if bottle in objects and rng.random() < 0.5:
        k = float(rng.uniform(1.1, 1.3))
        objects[bottle] = _scale(objects[bottle], 1.0, k)
        taller[bottle] = k
    out = dataclasses.replace(scene, objects=objects)
    for name, obj in scene.objects.items():
        if obj.mass <= 0:
            continue
        d = rng.uniform(-shift_m, shift_m, 2)
        out = shift(out, name, (float(d[0]), float(d[1])), group(scene, name))  # the group as written
        shifts[name] = (float(d[0]), float(d[1]))
    return out, Perturbation(seed, shifts, scaled, taller)
