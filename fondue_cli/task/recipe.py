"""Recipes: motion tasks, gripper actions and sensor-driven waits chained into a state machine.

A recipe (docs/recipe-format.md) names a scene and a list of steps. Each step is exactly
one of::

    move:    a motion task (duration, arms with goals, constraints) — goals `relative_to`
             objects of the scene; every arm starts where it is; both arms may move at once
    task:    the same, in a file of its own
    gripper: {arm, open: true | close: {width, force} | grasp: OBJECT[.FRAME] | release: true}
    wait:    {until: CONDITION, timeout: SECONDS}
    repeat:  {steps: [...], until: CONDITION, times: N, timeout: SECONDS}
    check:   CONDITION
    locate:  {objects: [OBJECT, ...], camera: CAMERA} — each object's pose (and size) from
             the camera's depth and segmentation: goals relative to it use the estimate

plus an optional ``name`` and ``on_failure: stop | {retry: N}``. Conditions and quantities
are expressions (:mod:`fondue_cli.task.expressions`) of the recipe's ``parameters``, the
scene's sensors and the contents of its objects (``caquelon.wine_ml``). An optional
top-level ``sweep:`` declares the perturbations of ``fondue sweep``
(:mod:`fondue_cli.task.perturbations`).

Loading checks the whole recipe with the quality of task files: every motion is validated
as a task at the place the arms will be after the previous steps (reach included), every
expression's names are known, every gripper names an arm and an object of the scene.
"""

from __future__ import annotations

import dataclasses
import difflib
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from fondue_cli.errors import Diagnostics, FondueError, Mark
from fondue_cli.task import expressions as ex
from fondue_cli.task import model as m
from fondue_cli.task.load import FORMAT_VERSION, StepContext, build_motion
from fondue_cli.task.perturbations import read_sweep
from fondue_cli.task.reader import Keys, Reader
from fondue_cli.task.scene import Scene, load_scene, read_scene, world_objects
from fondue_cli.task.yamlnodes import YMap, YNode, YScalar, parse_yaml, read_source

ACTIONS = ("move", "task", "gripper", "wait", "repeat", "check", "locate")
RUN_NAMES = ("elapsed_s",)  # names every condition may read: seconds since the recipe started
GRIPPER_MAX_WIDTH = 0.08  # m, the Panda hand fully open
GRIPPER_MAX_FORCE = 70.0  # N, the Panda hand's continuous force

# The keys of each mapping (docs/recipe-format.md); the JSON Schemas are made from them.
RECIPE_KEYS = Keys(("fondue", "recipe", "scene", "steps"),
                   ("parameters", "dt", "system", "planner", "tracking", "sweep"))
DEFAULT_KEYS = ("dt", "system", "planner", "tracking")  # the recipe's defaults for every motion
STEP_KEYS = Keys((), ("name", "on_failure"))  # besides exactly one of ACTIONS
ON_FAILURE_KEYS = Keys(("retry",))  # or the word `stop`
GRIPPER_ACTIONS = ("open", "close", "grasp", "release")  # exactly one of them
GRIPPER_KEYS = Keys(("arm",), GRIPPER_ACTIONS)
CLOSE_KEYS = Keys((), ("width", "force"))
WAIT_KEYS = Keys(("until", "timeout"))
REPEAT_KEYS = Keys(("steps",), ("until", "times", "timeout"))  # `until` and/or `times`
LOCATE_KEYS = Keys(("objects", "camera"))
LOCATE_SHAPES = ("cylinder", "box")  # the shapes a locate step fits (fondue_cli.geometry.shape_fit)
LOCATE_IMAGES = ("depth", "segmentation")  # what its camera must take


@dataclass(frozen=True)
class Step:
    """A step: where it is in the recipe (``path`` like "4" or "6.2"), its name and mark."""

    path: str
    name: str
    mark: Mark | None
    retries: int  # on failure: run again this many times, then stop safely

    kind = "step"

    def describe(self) -> str:
        return f"step {self.path} '{self.name}' ({self.kind})"


@dataclass(frozen=True)
class MoveStep(Step):
    """A motion: its YAML body, turned into a Task when the step starts (objects where they are)."""

    body: YNode  # a mapping when well formed; build_motion reports it otherwise
    arms: tuple[str, ...] = ()
    file: str = ""
    text: str = ""
    kind = "move"


@dataclass(frozen=True)
class GripperStep(Step):
    arm: str = ""
    action: str = "open"  # open | close | grasp | release
    width: float | None = None  # m, between the fingers
    force: float | None = None  # N
    target: str | None = None  # object or object.frame to grasp
    kind = "gripper"


@dataclass(frozen=True)
class WaitStep(Step):
    until: ex.Expression
    timeout: float = 0.0  # s
    kind = "wait"


@dataclass(frozen=True)
class RepeatStep(Step):
    steps: tuple[Step, ...] = ()
    until: ex.Expression | None = None
    times: int | None = None
    timeout: float | None = None
    kind = "repeat"


@dataclass(frozen=True)
class CheckStep(Step):
    condition: ex.Expression
    kind = "check"


@dataclass(frozen=True)
class LocateStep(Step):
    """Estimate the poses of ``objects`` from what ``camera`` sees (fondue_cli/recipe/locate.py)."""

    objects: tuple[str, ...] = ()
    camera: str = ""
    kind = "locate"


@dataclass(frozen=True)
class Recipe:
    file: str
    name: str
    text: str
    parameters: dict[str, float]
    scene: Scene
    defaults: dict[str, YNode]  # dt / system / planner / tracking for every motion
    steps: tuple[Step, ...]
    previews: tuple[tuple[str, m.Task], ...] = ()  # (step path, task) as validated: arms where the steps leave them
    sweep: dict = field(default_factory=dict)  # `sweep:`: perturbation name -> Distribution, or False (off)

    def env(self) -> dict[str, float]:
        return dict(self.parameters)


def is_recipe(path: str | Path) -> bool:
    """Whether a YAML file is a recipe (it has a top-level ``recipe:`` key)."""
    try:
        head = read_source(path)
    except FondueError:  # unreadable: loading it as a task reports why
        return False
    return any(line.startswith("recipe:") for line in head.splitlines())


def load_recipe(path: str | Path, check_reach: bool = True) -> Recipe:
    path = Path(path)
    text = read_source(path)
    diags = Diagnostics(str(path))
    recipe = _RecipeBuilder(Reader(diags), str(path), text).build(parse_yaml(text, str(path)), check_reach)
    diags.raise_if_any()
    assert recipe is not None
    return recipe


class _RecipeBuilder:
    def __init__(self, reader: Reader, file: str, text: str):
        self.r = reader
        self.file = file
        self.text = text
        self.dir = Path(file).parent
        self.names: set[str] = set(RUN_NAMES)
        self.scene: Scene | None = None

    def build(self, root: YNode, check_reach: bool) -> Recipe | None:
        r = self.r
        top = r.mapping(root, "the recipe", *RECIPE_KEYS)
        if top is None:
            return None
        version = top.get("fondue")
        v = version.value if isinstance(version, YScalar) else None
        if v != FORMAT_VERSION or isinstance(v, bool):
            r.error(f"unsupported format version {v!r}", version,
                    f"this fondue reads `fondue: {FORMAT_VERSION}`")
        name = r.string(top.get("recipe"), "recipe")
        params = self._parameters(top.get("parameters"))
        self.scene = self._scene(top.get("scene"))
        if self.scene is not None:
            self.names |= self.scene.names()
        self.names |= set(params)
        if self.scene is not None:  # the scene's quantities may use the recipe's parameters
            for obj in self.scene.objects.values():
                for cname, e in obj.contents.items():
                    for n in sorted(e.names - set(params)):
                        r.error(f"objects.{obj.name}.contents.{cname} = '{e}' reads '{n}', which is not "
                                "a parameter of the recipe", obj.mark,
                                f"add it under `parameters:` (known: {', '.join(params) or 'none'})")
                    if e.names <= set(params):  # known now: evaluated as the kitchen will
                        try:
                            e.evaluate(params)
                        except ex.ExpressionError as err:
                            where = e.mark or obj.mark
                            r.error(f"objects.{obj.name}.contents.{cname}: {err}",
                                    Mark(where.file, where.line, where.column + err.column - 1)
                                    if where else None)
        defaults = {k: top.entries[k] for k in DEFAULT_KEYS if k in top}
        sweep = read_sweep(r, top.get("sweep"), self.scene) if "sweep" in top else {}
        steps = self._steps(top.get("steps"), "steps", "")
        if name is None or self.scene is None or steps is None:
            return None
        recipe = Recipe(self.file, name, self.text, params, self.scene, defaults, tuple(steps))
        previews = validate_motions(recipe, self.r.diags, check_reach)
        return Recipe(self.file, name, self.text, params, self.scene, defaults, tuple(steps), tuple(previews),
                      sweep)

    def _parameters(self, node: YNode | None) -> dict[str, float]:
        out: dict[str, float] = {}
        pm = self.r.mapping(node, "parameters", optional=node.keys() if isinstance(node, YMap) else ())
        for key, val in (pm.entries.items() if pm is not None else ()):
            v = self.r.number(val, f"parameters.{key}")
            if v is not None:
                out[key] = v
        return out

    def _scene(self, node: YNode | None) -> Scene | None:
        if isinstance(node, YScalar) and isinstance(node.value, str):
            path = self.dir / node.value
            if not path.exists():
                self.r.error(f"the scene file {node.value} does not exist (looked for {path})", node,
                             "scene paths are relative to the recipe's folder")
                return None
            if not path.is_file():
                self.r.error(f"the scene {node.value} is not a file (looked for {path})", node,
                             "name the scene's YAML file, e.g. scenes/fonduebot.yaml")
                return None
            try:
                return load_scene(path)
            except FondueError as err:
                self.r.diags.extend(err.diagnostics)
                return None
        return read_scene(node, self.file, self.r, "scene")

    # -- steps -----------------------------------------------------------------------------

    def _steps(self, node: YNode | None, what: str, prefix: str) -> list[Step] | None:
        seq = self.r.sequence(node, what)
        if seq is None:
            return None
        if len(seq) == 0:
            self.r.error(f"{what} is empty", seq, "a recipe needs at least one step")
            return None
        out = []
        for i, item in enumerate(seq):
            step = self._step(item, f"{prefix}{i}")
            if step is not None:
                out.append(step)
        return out

    def _step(self, node: YNode, path: str) -> Step | None:
        r = self.r
        what = f"step {path}"
        if not isinstance(node, YMap):
            r.error(f"{what} must be a mapping with one of {', '.join(ACTIONS)}, not {node.describe()}", node)
            return None
        actions = [k for k in node.keys() if k in ACTIONS]
        if len(actions) != 1:
            r.error(f"{what} must have exactly one of {', '.join(ACTIONS)}"
                    + (f", not {' and '.join(actions)}" if actions else ""), node)
            return None
        action = actions[0]
        sm = r.mapping(node, what, STEP_KEYS.required + (action,), STEP_KEYS.optional)
        if sm is None:
            return None
        name = r.string(sm.get("name"), f"{what}.name") if "name" in sm else f"{action} {path}"
        retries = self._on_failure(sm.entries["on_failure"], what) if "on_failure" in sm else 0
        base = dict(path=path, name=name or f"{action} {path}", mark=sm.mark, retries=retries or 0)
        return getattr(self, f"_{action}")(sm.get(action), f"{what} ({action})", base)

    def _on_failure(self, node: YNode, what: str) -> int | None:
        if isinstance(node, YScalar) and node.value == "stop":
            return 0
        fm = self.r.mapping(node, f"{what}.on_failure", *ON_FAILURE_KEYS)
        if fm is None:
            self.r.error(f"{what}.on_failure must be `stop` or {{retry: N}}", node)
            return None
        return self.r.integer(fm.get("retry"), f"{what}.on_failure.retry", lo=0)

    def _move(self, node: YNode, what: str, base: dict) -> Step | None:
        if not isinstance(node, YMap):
            self.r.error(f"{what} must be a motion (duration, arms, constraints), not {node.describe()}", node)
            return None
        anode = node.get("arms")
        arms = tuple(anode.keys()) if isinstance(anode, YMap) else ()
        return MoveStep(**base, body=node, arms=arms, file=self.file, text=self.text)

    def _task(self, node: YNode, what: str, base: dict) -> Step | None:
        rel = self.r.string(node, what)
        if rel is None:
            return None
        path = self.dir / rel
        if not path.is_file():
            self.r.error(f"{what}: no such task file {rel} (looked for {path})", node,
                         "task paths are relative to the recipe's folder")
            return None
        try:
            text = read_source(path)
            root = parse_yaml(text, str(path))
        except FondueError as err:  # the task file's own mistakes, at their places in it
            self.r.diags.extend(err.diagnostics)
            return None
        if isinstance(root, YMap) and "fondue" in root.entries:
            root = YMap(root.mark, {k: v for k, v in root.entries.items() if k != "fondue"}, root.key_marks)
        anode = root.get("arms") if isinstance(root, YMap) else None
        arms = tuple(anode.keys()) if isinstance(anode, YMap) else ()
        return MoveStep(**base, body=root, arms=arms, file=str(path), text=text)

    def _arm(self, node: YNode | None, what: str) -> str | None:
        arm = self.r.string(node, what)
        if arm is not None and self.scene is not None and arm not in self.scene.bases:
            self.r.error(f"{what} names the unknown arm '{arm}'", node,
                         f"the scene's arms are: {', '.join(self.scene.bases)}")
            return None
        return arm

    def _gripper(self, node: YNode, what: str, base: dict) -> Step | None:
        r = self.r
        gm = r.mapping(node, what, *GRIPPER_KEYS)
        if gm is None:
            return None
        arm = self._arm(gm.get("arm"), f"{what}.arm")
        acts = [k for k in GRIPPER_ACTIONS if k in gm]
        if len(acts) != 1:
            r.error(f"{what} needs exactly one of open, close, grasp, release", gm)
            return None
        act = acts[0]
        width = force = target = None
        if act in ("open", "release"):
            if r.boolean(gm.get(act), f"{what}.{act}") is not True:
                r.error(f"{what}.{act} must be `true`", gm.get(act))
                return None
        elif act == "close":
            cm = r.mapping(gm.get("close"), f"{what}.close", *CLOSE_KEYS)
            if cm is None:
                return None
            width = r.number(cm.get("width"), f"{what}.close.width", nonnegative=True, hi=None,
                             unit="m") if "width" in cm else 0.0
            force = r.number(cm.get("force"), f"{what}.close.force", positive=True, unit="N") if "force" in cm else 20.0
            if width is not None and width > GRIPPER_MAX_WIDTH:
                r.error(f"{what}.close.width = {width:g} m is wider than the Panda hand opens "
                        f"({GRIPPER_MAX_WIDTH} m)", cm.get("width"))
                return None
            if force is not None and force > GRIPPER_MAX_FORCE:
                r.error(f"{what}.close.force = {force:g} N is more than the Panda hand's "
                        f"{GRIPPER_MAX_FORCE:g} N", cm.get("force"))
                return None
        else:
            target = r.string(gm.get("grasp"), f"{what}.grasp")
            if target is not None and self.scene is not None:
                obj = target.split(".")[0]
                known = world_objects(self.scene)
                if target not in known:
                    close = difflib.get_close_matches(target, list(known), n=1)
                    r.error(f"{what}.grasp names the unknown object or frame '{target}'", gm.get("grasp"),
                            f"did you mean '{close[0]}'?" if close else f"objects: {', '.join(self.scene.objects)}")
                    return None
                if self.scene.objects[obj].mass <= 0:
                    r.error(f"{what}.grasp: '{obj}' is fixed in place (no mass in the scene)", gm.get("grasp"),
                            f"give objects.{obj} a mass to make it movable")
                    return None
            force = 40.0
        if arm is None or (act == "close" and (width is None or force is None)) or (act == "grasp" and target is None):
            return None
        return GripperStep(**base, arm=arm, action=act, width=width, force=force, target=target)

    def _condition(self, node: YNode | None, what: str) -> ex.Expression | None:
        r = self.r
        if not isinstance(node, YScalar) or not isinstance(node.value, str):
            r.error(f"{what} must be a condition such as `pot_temperature >= 73`", node)
            return None
        try:
            e = dataclasses.replace(ex.parse(node.value, "condition"), mark=node.mark)
        except ex.ExpressionError as err:
            r.error(f"{what}: {err}", Mark(node.mark.file, node.mark.line, node.mark.column + err.column - 1))
            return None
        # without a scene (it could not be read: reported once, at `scene:`) its names are
        # unknown, and every condition reading one would only repeat that
        unknown = sorted(e.names - self.names) if self.scene is not None else []
        for n in unknown:
            close = difflib.get_close_matches(n, sorted(self.names), n=1)
            r.error(f"{what} reads '{n}', which neither the parameters nor the scene define", node,
                    f"did you mean '{close[0]}'?" if close else f"known names: {', '.join(sorted(self.names))}")
        return None if unknown else e

    def _wait(self, node: YNode, what: str, base: dict) -> Step | None:
        wm = self.r.mapping(node, what, *WAIT_KEYS)
        if wm is None:
            return None
        until = self._condition(wm.get("until"), f"{what}.until")
        timeout = self.r.number(wm.get("timeout"), f"{what}.timeout", positive=True, unit="s")
        if until is None or timeout is None:
            return None
        return WaitStep(**base, until=until, timeout=timeout)

    def _repeat(self, node: YNode, what: str, base: dict) -> Step | None:
        r = self.r
        rm = r.mapping(node, what, *REPEAT_KEYS)
        if rm is None:
            return None
        if "until" not in rm and "times" not in rm:
            r.error(f"{what} repeats forever", rm, "give `until: CONDITION` and/or `times: N`")
            return None
        until = self._condition(rm.get("until"), f"{what}.until") if "until" in rm else None
        times = r.integer(rm.get("times"), f"{what}.times", lo=1) if "times" in rm else None
        timeout = r.number(rm.get("timeout"), f"{what}.timeout", positive=True, unit="s") if "timeout" in rm else None
        steps = self._steps(rm.get("steps"), f"{what}.steps", f"{base['path']}.")
        if steps is None or ("until" in rm and until is None) or ("times" in rm and times is None):
            return None
        return RepeatStep(**base, steps=tuple(steps), until=until, times=times, timeout=timeout)

    def _locate(self, node: YNode, what: str, base: dict) -> Step | None:
        r = self.r
        lm = r.mapping(node, what, *LOCATE_KEYS)
        if lm is None or self.scene is None:
            return None
        scene = self.scene
        ok = True
        seq = r.sequence(lm.get("objects"), f"{what}.objects")
        names: list[str] = []
        if seq is not None and len(seq) == 0:
            r.error(f"{what}.objects is empty", seq, "name the objects to locate, e.g. [caquelon, wine_bottle]")
            ok = False
        for item in seq or ():
            name = r.string(item, f"{what}.objects")
            if name is None:
                ok = False
                continue
            obj = scene.objects.get(name)
            if obj is None:
                close = difflib.get_close_matches(name, list(scene.objects), n=1)
                r.error(f"{what}.objects names the unknown object '{name}'", item,
                        f"did you mean '{close[0]}'?" if close else f"objects: {', '.join(scene.objects)}")
                ok = False
            elif obj.shape is None or obj.shape["type"] not in LOCATE_SHAPES:
                kind = "no shape" if obj.shape is None else f"the shape {obj.shape['type']}"
                r.error(f"{what}: '{name}' has {kind}: a locate step fits its known shape to what the "
                        "camera sees", item, f"give objects.{name} a shape: {' or '.join(LOCATE_SHAPES)}")
                ok = False
            elif name in names:
                r.error(f"{what}.objects names '{name}' twice", item)
                ok = False
            else:
                names.append(name)
        camera = r.string(lm.get("camera"), f"{what}.camera")
        if camera is not None:
            spec = scene.cameras.get(camera)
            if spec is None:
                close = difflib.get_close_matches(camera, list(scene.cameras), n=1)
                r.error(f"{what}.camera names the unknown camera '{camera}'", lm.get("camera"),
                        f"did you mean '{close[0]}'?" if close else
                        (f"the scene's cameras: {', '.join(scene.cameras)}" if scene.cameras else
                         "the scene has no cameras: add one under `cameras:` (docs/recipe-format.md, Cameras)"))
                camera = None
            else:
                missing = [i for i in LOCATE_IMAGES if i not in spec.images]
                if missing:
                    r.error(f"{what}: the camera '{camera}' takes no {' and no '.join(missing)} image",
                            lm.get("camera"), f"a locate step needs its depth and segmentation: add "
                            f"{', '.join(missing)} to cameras.{camera}.images")
                    camera = None
        if not ok or camera is None or seq is None:
            return None
        return LocateStep(**base, objects=tuple(names), camera=camera)

    def _check(self, node: YNode, what: str, base: dict) -> Step | None:
        cond = self._condition(node, what)
        return None if cond is None else CheckStep(**base, condition=cond)


def arm_pose_after(task: m.Task, name: str) -> m.Pose:
    """Where an arm is after a motion: its goal, with the start's orientation if none given."""
    arm = task.arms[name]
    q = arm.goal.orientation if arm.goal.orientation is not None else arm.planned_start.orientation
    return m.Pose(arm.goal.position, q, np.zeros(3), np.zeros(3), arm.goal.mark, arm.goal.orientation_mark)


def motion_task(recipe: Recipe, step: MoveStep, starts: Mapping[str, m.Pose | None],
                poses: dict | None, diags: Diagnostics, check_reach: bool = True,
                frames: Mapping[str, tuple[np.ndarray, np.ndarray]] | None = None) -> m.Task | None:
    """The Task of a motion step with the arms at ``starts`` and the objects at ``poses``
    (``frames``: chosen candidates of frames, ``object.frame`` -> pose in the object frame)."""
    ctx = StepContext(world_objects(recipe.scene, poses, frames), recipe.scene.bases, starts,
                      recipe.defaults, f"{recipe.name}: {step.name}")
    return build_motion(step.body, step.file, step.text, ctx, diags, check_reach)


def goal_frames(body) -> dict[str, str]:
    """arm -> ``object.frame`` of every arm whose goal is written ``relative_to`` a frame
    (the step's YAML ``body``)."""
    out: dict[str, str] = {}
    arms = body.get("arms") if isinstance(body, YMap) else None
    if not isinstance(arms, YMap):
        return out
    for arm in arms.keys():
        node = arms.get(arm)
        goal = node.get("goal") if isinstance(node, YMap) else None
        rel = goal.get("relative_to") if isinstance(goal, YMap) else None
        name = rel.value if isinstance(rel, YScalar) else None
        if isinstance(name, str) and "." in name:
            out[str(arm)] = name
    return out


def candidates_of(recipe: Recipe, frame: str) -> tuple[tuple[np.ndarray, np.ndarray], ...]:
    """The candidate poses of ``object.frame`` (empty when it offers none)."""
    obj, _, fname = frame.partition(".")
    spec = recipe.scene.objects.get(obj)
    return spec.candidates.get(fname, ()) if spec is not None else ()


def validate_motions(recipe: Recipe, diags: Diagnostics, check_reach: bool = True) -> list[tuple[str, m.Task]]:
    """Check every motion where the arms will be after the steps before it (objects as placed).
    A goal at a frame with candidates takes the first candidate whose motion passes (the run
    scores them all where the arm is, recipe/grasps.py); the choice holds for the steps after."""
    starts: dict[str, m.Pose | None] = {a: None for a in recipe.scene.bases}
    out: list[tuple[str, m.Task]] = []
    frames: dict[str, tuple[np.ndarray, np.ndarray]] = {}

    def candidate_task(step: MoveStep) -> m.Task | None:
        open_ = [f for f in goal_frames(step.body).values() if candidates_of(recipe, f) and f not in frames]
        first = Diagnostics(diags.file)
        task = motion_task(recipe, step, dict(starts), None, first, check_reach, frames)
        if task is not None or not open_:
            diags.extend(first.items)
            return task
        for frame in open_:
            for pose in candidates_of(recipe, frame)[1:]:
                trial = Diagnostics(diags.file)
                task = motion_task(recipe, step, dict(starts), None, trial, check_reach, {**frames, frame: pose})
                if task is not None:
                    frames[frame] = pose
                    return task
        diags.extend(first.items)  # no candidate passes: the frame as written says why
        return None

    def walk(steps) -> None:
        for step in steps:
            if isinstance(step, MoveStep):
                task = candidate_task(step)
                if task is not None:
                    out.append((step.path, task))
                    for name in task.arms:
                        starts[name] = arm_pose_after(task, name)
            elif isinstance(step, RepeatStep):
                walk(step.steps)

    walk(recipe.steps)
    return out
