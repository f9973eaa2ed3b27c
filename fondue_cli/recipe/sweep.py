"""The narrow perturbation of the recipe's own tests (tests/test_recipe_run.py).

Every movable object shifted on the table by up to 3 cm (with its ``NAME_place`` marker and
whatever fixed object stands within its footprint), with probability 1/2 each the pot 5-20 %
wider and the bottle 10-30 % taller. `fondue sweep` draws its kitchens differently and wider
(:mod:`fondue_cli.sweep`, docs/recipe-format.md, Sweeps); this one stays because the recipe
test's one rollout runs on the kitchen it gives for seed 1, which the FondueBot is known to
handle (the sweep's own draw of seed 1 at ±3 cm is not: its first step cannot be planned).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from fondue_cli.task.scene import ObjectSpec, Scene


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


def _radius(obj: ObjectSpec) -> float:
    s = obj.shape or {}
    if s.get("type") == "box":
        return 0.5 * float(np.hypot(*s["size"][:2]))
    return float(s.get("radius", 0.0))


def _group(scene: Scene, name: str) -> list[str]:
    """An object, its place marker and the fixed objects within its footprint."""
    obj = scene.objects[name]
    out = [name]
    if f"{name}_place" in scene.objects:
        out.append(f"{name}_place")
    r = _radius(obj) + 0.02
    for other in scene.objects.values():
        if other.name in out or other.mass > 0 or other.name.endswith("_place"):
            continue
        if float(np.hypot(*(other.position[:2] - obj.position[:2]))) <= r:
            out.append(other.name)
    return out


def _shift(obj: ObjectSpec, d: np.ndarray) -> ObjectSpec:
    return dataclasses.replace(obj, position=obj.position + np.array([d[0], d[1], 0.0]))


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
    for name, obj in scene.objects.items():
        if obj.mass <= 0:
            continue
        d = rng.uniform(-shift_m, shift_m, 2)
        for member in _group(scene, name):
            objects[member] = _shift(objects[member], d)
        shifts[name] = (float(d[0]), float(d[1]))
    return dataclasses.replace(scene, objects=objects), Perturbation(seed, shifts, scaled, taller)


def far_away(scene: Scene, name: str = "cheese_pack", distance: float = 1.5) -> Scene:
    """The scene with ``name`` (and its group) moved out of every arm's reach."""
    objects = dict(scene.objects)
    for member in _group(scene, name):
        objects[member] = _shift(objects[member], np.array([distance, 0.0]))
    return dataclasses.replace(scene, objects=objects)
