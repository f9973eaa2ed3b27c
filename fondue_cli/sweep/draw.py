"""One seeded draw of a sweep's perturbations: the kitchen a rollout runs in.

Every drawn value has its own random stream, ``default_rng([seed, crc32(name), attempt])``,
so a rollout is reproducible from its seed alone, and turning one perturbation off or on
leaves the values of the others as they were. The values that place things (``position``,
``yaw``, ``diameter``, ``height``) are redrawn with ``attempt`` = 1, 2, ... until the kitchen
is physically sensible (:mod:`fondue_cli.sweep.layout`), at most :data:`MAX_ATTEMPTS` times;
the draw records how many attempts it took (``layout_attempts``) and, if none fitted, why.

A draw gives two scenes: :attr:`Draw.scene`, the kitchen as the recipe knows it (objects
moved, turned, resized, reweighed; burners' powers changed), and :attr:`Draw.world_scene`,
the same kitchen with the arms' bases where they really stand (``base_position``,
``base_yaw``: a calibration error the recipe does not know about). What the scene cannot say
(friction coefficients, the thermometers' offsets and noise, the model-error level) is in
the draw for the rollout to apply to its world.
"""

from __future__ import annotations

import dataclasses
import math
import zlib
from dataclasses import dataclass, field

import numpy as np

from fondue_cli.sensors.thermal import PotThermalModel
from fondue_cli.sweep import layout
from fondue_cli.task import scene_edit as se
from fondue_cli.task.perturbations import Distribution, split, value_name
from fondue_cli.task.scene import Scene

MAX_ATTEMPTS = 100
LAYOUT_KINDS = ("position_x", "position_y", "yaw", "diameter", "height")


@dataclass(frozen=True)
class Draw:
    seed: int
    values: dict[str, float]  # value name (caquelon.position_x, ...) -> drawn value, in its unit
    scene: Scene  # as the recipe knows it
    world_scene: Scene  # as it is (the bases where they really stand)
    friction: dict[str, float] = field(default_factory=dict)  # object -> lateral friction coefficient
    thermometers: dict[str, tuple[float, float]] = field(default_factory=dict)  # sensor -> (offset, noise std) degC
    model_error: float = 0.0
    layout_attempts: int = 1
    rejected: tuple[str, ...] = ()  # why no attempt gave a sensible kitchen (empty: one did)


def sample(d: Distribution, rng: np.random.Generator) -> float:
    """One value of ``d``: uniform on [lo, hi], or normal redrawn until within [lo, hi]."""
    if d.kind == "uniform":
        return float(rng.uniform(d.lo, d.hi)) if d.hi > d.lo else d.lo
    for _ in range(1000):
        v = float(rng.normal(d.mean, d.std))
        if d.lo <= v <= d.hi:
            return v
    return float(min(max(d.mean, d.lo), d.hi))


def _rng(seed: int, name: str, attempt: int) -> np.random.Generator:
    return np.random.default_rng([seed, zlib.crc32(name.encode()), attempt])


def values(space: dict[str, Distribution], seed: int, attempt: int = 0) -> dict[str, float]:
    """The drawn values of ``space`` for ``seed`` (placing values from ``attempt``'s streams)."""
    out = {}
    for name, d in space.items():
        a = attempt if split(name)[1] in LAYOUT_KINDS else 0
        out[name] = sample(d, _rng(seed, name, a))
    return out


def apply(scene: Scene, v: dict[str, float]) -> tuple[Scene, Scene]:
    """(the recipe's scene, the world's scene) with the values ``v`` applied to ``scene``."""
    groups = {n: se.group(scene, n) for n, o in scene.objects.items() if o.mass > 0}
    out = scene
    for name in sorted(groups):  # resize, turn about the centre, then shift
        members = groups[name]
        if f"{name}.diameter" in v:
            out = se.widen(out, name, v[f"{name}.diameter"], members)
        if f"{name}.height" in v:
            out = se.heighten(out, name, v[f"{name}.height"], members)
        if f"{name}.yaw" in v:
            out = se.turn(out, name, math.radians(v[f"{name}.yaw"]), members)
        d = (v.get(f"{name}.position_x", 0.0), v.get(f"{name}.position_y", 0.0))
        if d != (0.0, 0.0):
            out = se.shift(out, name, d, members)
        if f"{name}.mass" in v:
            out = se.reweigh(out, name, v[f"{name}.mass"])
    sensors = dict(out.sensors)
    for sname, s in out.sensors.items():
        k = v.get(f"{sname}.burner_power")
        if k is not None:
            power = s.params.get("power_w", PotThermalModel.burner_power)
            sensors[sname] = dataclasses.replace(s, params={**s.params, "power_w": power * k})
    out = dataclasses.replace(out, sensors=sensors)
    world = out
    for arm in out.bases:
        d = (v.get(f"{arm}.base_position_x", 0.0), v.get(f"{arm}.base_position_y", 0.0))
        theta = math.radians(v.get(f"{arm}.base_yaw", 0.0))
        if d != (0.0, 0.0) or theta:
            world = se.move_base(world, arm, d, theta)
    return out, world


def draw(scene: Scene, space: dict[str, Distribution], seed: int) -> Draw:
    """The kitchen of rollout ``seed``: the first sensible layout of at most MAX_ATTEMPTS."""
    why: list[str] = []
    for attempt in range(MAX_ATTEMPTS):
        v = values(space, seed, attempt)
        recipe_scene, world_scene = apply(scene, v)
        why = layout.problems(recipe_scene, scene, world_scene.bases)
        if not why:
            break
    friction = {split(n)[0]: x for n, x in v.items() if split(n)[1] == "friction"}
    thermometers = {}
    for sname in scene.sensors:
        off, noise = v.get(value_name(sname, "thermometer_offset")), v.get(value_name(sname, "thermometer_noise"))
        if off is not None or noise is not None:
            thermometers[sname] = (off or 0.0, noise or 0.0)
    return Draw(seed, v, recipe_scene, world_scene, friction, thermometers, v.get("model_error", 0.0),
                attempt + 1, tuple(why))
