"""What a sweep may change in a recipe's kitchen: the perturbations, their ranges, their defaults.

A recipe's optional ``sweep:`` section (docs/recipe-format.md, "Sweeps") and ``fondue sweep
--vary NAME=DISTRIBUTION`` declare the perturbations of ``fondue sweep``; this module is
their vocabulary and their validation (every mistake at its file:line:column). Drawing and
applying them is :mod:`fondue_cli.sweep`'s business.

A perturbation is named ``KIND`` (every target of that kind: every movable object, every
arm, every thermal sensor) or ``TARGET.KIND`` (one of them; it overrides ``KIND`` for that
target), and is a distribution with its range::

    {uniform: [LO, HI]}                    # every value in [LO, HI] equally likely
    {normal: [MEAN, STD], range: [LO, HI]} # a normal distribution, redrawn until in range
    off                                    # no perturbation (e.g. to turn a default off)

The kinds (:data:`KINDS`) and their units; ``scale`` multiplies the scene's value:

========================  ======  ========  ====================================================
kind                      target  unit      what is drawn
========================  ======  ========  ====================================================
``position``              object  m         a shift on the table, for x and for y
``yaw``                   object  degrees   a rotation about the vertical through its centre
``diameter``              object  scale     a cylinder's diameter (its frames and parts move out)
``height``                object  scale     a cylinder's or box's height (its bottom stays)
``mass``                  object  scale     its mass
``friction``              object  (none)    its lateral friction coefficient in the simulator
``burner_power``          sensor  scale     the burner's power in the sensor's heat model
``thermometer_noise``     sensor  degC      the standard deviation of the reading's noise
``thermometer_offset``    sensor  degC      an offset added to every reading
``model_error``           (none)  (none)    the level of ``--model-error`` (arm inertias, joint
                                            friction and torque noise)
``base_position``         arm     m         where the base really is against where the
                                            recipe believes it is, for x and for y
``base_yaw``              arm     degrees   the same, a rotation about the vertical
========================  ======  ========  ====================================================

Object kinds apply to the movable objects (a mass in the scene) and move what belongs to
them: their place marker (``NAME_place``, or a shapeless ``*_place`` marker where they stand,
such as ``bottle_place``) and the fixed objects within their footprint (the burner
under the pot, the probe on it). :data:`DEFAULTS` are the issue's: ±10 cm, ±30°, the pot's
diameter ±20 %, the bottle's height ±30 %, masses ±20 %, friction 0.4-1.0, the burner's
power ±20 %, thermometer noise up to 0.5 °C and offset ±1 °C, model error up to 0.1, bases
±1 cm and ±1°. A recipe's ``sweep:`` entries replace the defaults of the same name (``off``
removes one); ``--vary`` entries replace both.
"""

from __future__ import annotations

import difflib
from dataclasses import dataclass

from fondue_cli.errors import Mark
from fondue_cli.task.reader import Reader
from fondue_cli.task.scene import Scene
from fondue_cli.task.yamlnodes import YMap, YNode, YScalar

OBJECT, SENSOR, ARM, SCENE = "object", "sensor", "arm", "scene"


@dataclass(frozen=True)
class Kind:
    """A kind of perturbation: what it targets, its unit and the values it may take."""

    name: str
    target: str  # OBJECT | SENSOR | ARM | SCENE
    unit: str  # "m", "deg", "scale", "degC" or ""
    lo: float  # admissible values
    hi: float
    axes: tuple[str, ...] = ("",)  # drawn once per axis (x and y for shifts)
    shapes: tuple[str, ...] = ()  # object shapes it applies to (empty: any)


KINDS: dict[str, Kind] = {k.name: k for k in (
    Kind("position", OBJECT, "m", -1.0, 1.0, ("x", "y")),
    Kind("yaw", OBJECT, "deg", -180.0, 180.0),
    Kind("diameter", OBJECT, "scale", 0.1, 10.0, shapes=("cylinder",)),
    Kind("height", OBJECT, "scale", 0.1, 10.0, shapes=("cylinder", "box")),
    Kind("mass", OBJECT, "scale", 0.01, 100.0),  # 0 would fix it in place
    Kind("friction", OBJECT, "", 0.0, 10.0),
    Kind("burner_power", SENSOR, "scale", 0.0, 10.0),
    Kind("thermometer_noise", SENSOR, "degC", 0.0, 20.0),
    Kind("thermometer_offset", SENSOR, "degC", -20.0, 20.0),
    Kind("model_error", SCENE, "", 0.0, 0.5),
    Kind("base_position", ARM, "m", -0.1, 0.1, ("x", "y")),
    Kind("base_yaw", ARM, "deg", -10.0, 10.0),
)}


@dataclass(frozen=True)
class Distribution:
    """``uniform`` on [lo, hi], or ``normal`` (mean, std) redrawn until within [lo, hi]."""

    kind: str  # "uniform" | "normal"
    lo: float
    hi: float
    mean: float = 0.0
    std: float = 0.0

    def describe(self) -> dict:
        """The JSON form (as in a recipe): {"uniform": [lo, hi]} or {"normal": [m, s], "range": [lo, hi]}."""
        if self.kind == "uniform":
            return {"uniform": [self.lo, self.hi]}
        return {"normal": [self.mean, self.std], "range": [self.lo, self.hi]}

    def text(self) -> str:
        """The YAML flow form, for a command line (``--vary NAME='TEXT'``)."""
        if self.kind == "uniform":
            return f"{{uniform: [{self.lo:g}, {self.hi:g}]}}"
        return f"{{normal: [{self.mean:g}, {self.std:g}], range: [{self.lo:g}, {self.hi:g}]}}"


#: The issue's default ranges (``TARGET.KIND`` entries apply when the scene has that target).
DEFAULTS: dict[str, Distribution] = {
    "position": Distribution("uniform", -0.10, 0.10),
    "yaw": Distribution("uniform", -30.0, 30.0),
    "caquelon.diameter": Distribution("uniform", 0.8, 1.2),
    "wine_bottle.height": Distribution("uniform", 0.7, 1.3),
    "mass": Distribution("uniform", 0.8, 1.2),
    "friction": Distribution("uniform", 0.4, 1.0),
    "burner_power": Distribution("uniform", 0.8, 1.2),
    "thermometer_noise": Distribution("uniform", 0.0, 0.5),
    "thermometer_offset": Distribution("uniform", -1.0, 1.0),
    "model_error": Distribution("uniform", 0.0, 0.1),
    "base_position": Distribution("uniform", -0.01, 0.01),
    "base_yaw": Distribution("uniform", -1.0, 1.0),
}


def targets(scene: Scene, kind: Kind) -> list[str]:
    """What a kind applies to in ``scene`` (sorted): movable objects (of the kind's shapes),
    thermal-model sensors, arms, or [""] for the scene as a whole."""
    if kind.target == OBJECT:
        return sorted(n for n, o in scene.objects.items() if o.mass > 0 and
                      (not kind.shapes or (o.shape or {}).get("type") in kind.shapes))
    if kind.target == SENSOR:
        return sorted(n for n, s in scene.sensors.items() if s.model is not None)
    if kind.target == ARM:
        return sorted(scene.bases)
    return [""]


def split(name: str) -> tuple[str, str]:
    """``TARGET.KIND`` -> (TARGET, KIND); ``KIND`` -> ("", KIND)."""
    target, _, kind = name.rpartition(".")
    return target, kind


def read_distribution(r: Reader, node: YNode | None, what: str, kind: Kind) -> Distribution | None | bool:
    """A distribution, False for ``off``, None after recording what is wrong."""
    if isinstance(node, YScalar) and node.value in ("off", False):
        return False
    shape = "`{uniform: [LO, HI]}`, `{normal: [MEAN, STD], range: [LO, HI]}` or `off`"
    if not isinstance(node, YMap) or not ({"uniform", "normal"} & set(node.keys())):
        r.error(f"{what} must be a distribution: {shape}, not {node.describe() if node else 'nothing'}",
                node, "e.g. `{uniform: [-0.1, 0.1]}`")
        return None
    unit = {"deg": "degrees", "degC": "degrees C", "scale": "a factor"}.get(kind.unit, kind.unit)
    if "uniform" in node:
        m = r.mapping(node, what, required=("uniform",))
        lohi = r.vector(m.get("uniform"), f"{what}.uniform", 2, unit=unit) if m is not None else None
        mean = std = 0.0
        at = node.get("uniform")
    else:
        m = r.mapping(node, what, required=("normal", "range"))
        if m is None or "range" not in m:
            return None
        ms = r.vector(m.get("normal"), f"{what}.normal", 2, unit=unit)
        lohi = r.vector(m.get("range"), f"{what}.range", 2, unit=unit)
        if ms is None:
            return None
        mean, std = float(ms[0]), float(ms[1])
        if std <= 0:
            r.error(f"{what}.normal: the standard deviation must be positive, not {std:g}", m.get("normal"))
            return None
        at = m.get("range")
    if lohi is None:
        return None
    lo, hi = float(lohi[0]), float(lohi[1])
    if lo > hi:
        r.error(f"{what}: the range [{lo:g}, {hi:g}] is upside down", at, f"write [{hi:g}, {lo:g}]")
        return None
    if lo < kind.lo or hi > kind.hi:
        r.error(f"{what}: [{lo:g}, {hi:g}] leaves the values a {kind.name} may take "
                f"([{kind.lo:g}, {kind.hi:g}]{', ' + unit if unit else ''})", at)
        return None
    if "normal" in node and not lo <= mean <= hi:
        r.error(f"{what}: the mean {mean:g} is outside its range [{lo:g}, {hi:g}]", node.get("normal"))
        return None
    return Distribution("normal" if "normal" in node else "uniform", lo, hi, mean, std)


def read_entry(r: Reader, name: str, node: YNode | None, name_at: YNode | Mark | None, what: str,
               scene: Scene | None) -> Distribution | None | bool:
    """One ``NAME: DISTRIBUTION`` entry, checked against the kinds and the scene's targets."""
    target, kname = split(name)
    kind = KINDS.get(kname)
    if kind is None:
        close = difflib.get_close_matches(kname, list(KINDS), n=1)
        r.error(f"{what}: unknown perturbation '{kname}'", name_at,
                f"did you mean '{close[0]}'?" if close else f"perturbations: {', '.join(KINDS)}")
        return None
    if target and kind.target == SCENE:
        r.error(f"{what}: {kname} applies to the whole scene, not to '{target}'", name_at, f"write `{kname}:`")
        return None
    if target and scene is not None:
        known = targets(scene, kind)
        if target not in known:
            anything: list[str] = [*scene.objects, *scene.sensors, *scene.bases]
            why = f"the scene has no {kind.target} '{target}'"
            if kind.target == OBJECT and target in scene.objects:
                o = scene.objects[target]
                why = (f"'{target}' is fixed in place (no mass in the scene)" if o.mass <= 0 else
                       f"'{target}' is a {(o.shape or {}).get('type', 'marker')}, and {kname} "
                       f"applies to a {' or '.join(kind.shapes)}")
            pool = known or anything
            close = difflib.get_close_matches(target, pool, n=1, cutoff=0.5)
            r.error(f"{what}: {why}", name_at,
                    f"did you mean '{close[0]}.{kname}'?" if close and close[0] != target
                    else f"{kname} applies to: {', '.join(known) or 'nothing in this scene'}")
            return None
    return read_distribution(r, node, what, kind)


def read_sweep(r: Reader, node: YNode | None, scene: Scene | None) -> dict[str, Distribution | bool]:
    """A recipe's ``sweep:`` section: name -> distribution (False: ``off``)."""
    out: dict[str, Distribution | bool] = {}
    sm = r.mapping(node, "sweep", optional=node.keys() if isinstance(node, YMap) else ())
    if sm is None:
        return out
    for name in sm.keys():
        d = read_entry(r, name, sm.get(name), sm.key_mark(name), f"sweep.{name}", scene)
        if d is not None:
            out[name] = d
    return out


def space(declared: dict[str, Distribution | bool], scene: Scene,
          defaults: dict[str, Distribution] | None = None) -> dict[str, Distribution]:
    """The perturbations a sweep draws, as ``TARGET.KIND[_AXIS]`` -> distribution.

    ``declared`` (the recipe's ``sweep:`` and ``--vary``, later entries winning) replaces the
    defaults of the same name; a ``TARGET.KIND`` entry beats a ``KIND`` entry for that target.
    Values are named like the rollouts' columns: ``caquelon.position_x``, ``caquelon.yaw``,
    ``left.base_yaw``, ``pot_temperature.thermometer_offset``, ``model_error``.
    """
    merged: dict[str, Distribution | bool] = dict(DEFAULTS if defaults is None else defaults)
    merged.update(declared)
    out: dict[str, Distribution] = {}
    for kname, kind in KINDS.items():
        for target in targets(scene, kind):
            d = merged.get(f"{target}.{kname}", merged.get(kname, False)) if target else merged.get(kname, False)
            if d is False:
                continue
            assert isinstance(d, Distribution)
            for axis in kind.axes:
                out[value_name(target, kname, axis)] = d
    return out


def value_name(target: str, kind: str, axis: str = "") -> str:
    """``caquelon`` ``position`` ``x`` -> ``caquelon.position_x``; ``""`` ``model_error`` -> ``model_error``."""
    name = f"{kind}_{axis}" if axis else kind
    return f"{target}.{name}" if target else name


def unit_of(value: str) -> str:
    """The unit of a drawn value's name (``caquelon.position_x`` -> ``m``)."""
    kind = split(value)[1]
    for k in KINDS.values():
        if kind == k.name or any(kind == f"{k.name}_{a}" for a in k.axes if a):
            return k.unit
    return ""
