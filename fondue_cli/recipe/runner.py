"""The recipe's state machine (thesis 4.2.4, fig. 4.31): run the steps, retry, stop safely.

Each step runs against the world as it is when the step starts: a motion is turned into a
task from the arms' current poses and the objects' poses as the recipe knows them
(:func:`fondue_cli.task.recipe.motion_task`), every arm that the step does not move holds
where it is, and the plan is tracked by the same run loop as `fondue run` on a task. A
failing step is retried as its ``on_failure`` says; a step that still fails ends the
recipe: the arms are held still and the result says which step failed and why.

What the recipe knows of the objects (:attr:`RecipeRunner.known`) is where its scene puts
them — the simulator's truth unless the kitchen is hidden from it (``fondue sweep
--hidden``) — then where a ``locate`` step found them (:mod:`fondue_cli.recipe.locate`),
and an object in a hand moves with the hand: grasped at ``T_o`` (believed) with the tool at
``T_t``, it is believed at ``T_t' T_t⁻¹ T_o`` when the tool is at ``T_t'``, and where it was
let go of after that.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from fondue_cli.backends.base import RobotState, Stop
from fondue_cli.errors import Diagnostics, FondueError
from fondue_cli.exceptions import ExpressionError
from fondue_cli.geometry import quaternion as quat
from fondue_cli.logs.record import Event
from fondue_cli.planning.plan import Plan
from fondue_cli.planning.verdict import feasible_plan
from fondue_cli.recipe import grasps
from fondue_cli.recipe import locate as loc
from fondue_cli.recipe.clearance import arm_joints, kitchen_clearance, reached_objects
from fondue_cli.recipe.progress import Gauge, Progress
from fondue_cli.recipe.world import RecipeWorld
from fondue_cli.run.kinematic import follow_plan
from fondue_cli.run.loop import arm_models, run_plan
from fondue_cli.run.outcome import RunResult
from fondue_cli.task import model as m
from fondue_cli.task import recipe as rc

WAIT_STEP_S = 1.0  # fast-forward resolution of a wait with nothing pouring
POUR_STEP_S = 0.05  # while something pours


@dataclass
class StepResult:
    """One executed step (a repeated step appears once per round)."""

    path: str
    name: str
    kind: str
    ok: bool
    duration_s: float  # simulated time
    reason: str | None = None
    attempts: int = 1
    run: RunResult | None = None  # for motions
    #: candidate grasps chosen by this motion: (arm, object.frame, the candidate's index and
    #: turn in degrees (None for an extra pose), its margin μ)
    grasps: list[tuple[str, str, int, float | None, float]] = field(default_factory=list)
    wall_end_s: float = 0.0  # wall time from the recipe's start to this step's end (s)


@dataclass
class RecipeResult:
    recipe: rc.Recipe
    steps: list[StepResult] = field(default_factory=list)
    ok: bool = True
    reason: str | None = None
    stopped: bool = False
    wall_s: float = 0.0
    sim_s: float = 0.0
    temperatures: list[tuple[float, float]] = field(default_factory=list)  # (t, pot_temperature)
    events: list[Event] = field(default_factory=list)
    #: object -> what the last locate step found of it (docs/run-report.md, ``locate``)
    located: dict[str, dict] = field(default_factory=dict)


class RecipeRunner:
    """Runs a recipe on a :class:`RecipeWorld`.

    ``progress(event)`` is called for people with a :class:`~fondue_cli.recipe.progress.Progress`
    (a top-level step started / finished, a wait's or a repeat's progress towards its
    condition, a failure), between control phases, never inside a control cycle; ``log`` (a
    :class:`~fondue_cli.recipe.log.RecipeLog`) records it all.
    """

    def __init__(self, recipe: rc.Recipe, world: RecipeWorld, controller: str | None = None,
                 model_error: float = 0.0, seed: int = 0,
                 progress: Callable[[Progress], None] | None = None,
                 log=None, fidelity: str = "physics",
                 known: dict[str, tuple[np.ndarray, np.ndarray]] | None = None) -> None:
        self.recipe = recipe
        self.world = world
        self.controller = controller
        self.model_error = model_error
        self.seed = seed
        self.progress = progress or (lambda event: None)
        self.log = log
        #: physics: every motion tracked in PyBullet at 1 kHz (run_plan); kinematic: the arms
        #: put on the planned joints (fondue_cli.run.kinematic.follow_plan)
        self.fidelity = fidelity
        self.models = {name: m_ for name, m_ in
                       arm_models(_placeholder_task(recipe), model_error, seed).items()}
        self.result = RecipeResult(recipe)
        self.t0 = world.time
        self._plans: dict[tuple, Plan] = {}  # repeated motions from the same place: one plan
        self._w0 = time.perf_counter()  # the recipe's start (wall clock), set again by run()
        #: every scoring of candidate grasps: (step path, arm, the candidates scored)
        self.candidates: list[tuple[str, str, list[grasps.Candidate]]] = []
        self._chosen: list[tuple[str, grasps.Candidate]] = []
        self._index = 0  # the top-level step running (1-based), for the progress events
        self._top: rc.Step | None = None
        #: the objects' poses as the recipe knows them (module docstring): the world's
        #: (the scene told) unless ``known`` says otherwise (a hidden kitchen: the recipe's scene)
        self.known = {n: (np.asarray(p, float).copy(), np.asarray(q, float).copy())
                      for n, (p, q) in (known if known is not None else world.poses).items()}
        #: arm index -> (object, its believed pose in the tool frame: position, rotation);
        #: what the hands already hold (a resumed run) is where the world has it in the hand
        self._grips: dict[int, tuple[str, np.ndarray, np.ndarray]] = {
            i: (h.name, np.asarray(h.p, float).copy(), np.asarray(h.R, float).copy()) for i, h in world.held.items()}

    # ------------------------------------------------------------------ the world's state

    def poses(self) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """The objects' poses as the recipe knows them now (held ones carried by their hand)."""
        out = dict(self.known)
        for arm, (name, p_h, R_h) in self._grips.items():
            p, R = self.world.tool_pose(arm)
            out[name] = (p + R @ p_h, quat.from_matrix(R @ R_h))
        return out

    def _gripped(self, step: rc.GripperStep) -> None:
        """What the recipe knows after a gripper action that worked."""
        arm = self.world.arm_names.index(step.arm)
        if step.action == "grasp" and step.target is not None:
            name = step.target.split(".")[0]
            p, R = self.world.tool_pose(arm)
            po, qo = self.poses().get(name, self.world.poses[name])
            self._grips[arm] = (name, R.T @ (po - p), R.T @ quat.to_matrix(qo))
        elif step.action in ("open", "release") and arm in self._grips:
            name = self._grips[arm][0]
            self.known[name] = self.poses()[name]
            del self._grips[arm]

    def env(self) -> dict[str, float]:
        env = dict(self.recipe.parameters)
        env.update(self.world.quantities())
        env["elapsed_s"] = self.world.time - self.t0
        return env

    def arm_poses(self) -> dict[str, m.Pose]:
        out = {}
        st = RobotState()
        for i, name in enumerate(self.world.arm_names):
            self.world.read(i, st)
            p, R = self.models[name].tool_pose(st.q)
            out[name] = m.Pose(p, quat.from_matrix(R), np.zeros(3), np.zeros(3))
        return out

    def _note_temperature(self) -> None:
        for _sname, pot in self.world.state.pots.items():
            self.result.temperatures.append((self.world.time, pot.temperature))
            break

    # ------------------------------------------------------------------ running

    def run(self, from_step: int = 0) -> RecipeResult:
        w0 = self._w0 = time.perf_counter()
        try:
            for i, step in enumerate(self.recipe.steps[from_step:], start=from_step + 1):
                self._index, self._top = i, step
                if not self._run_with_retries(step):
                    break
        finally:
            self.result.wall_s = time.perf_counter() - w0
            self.result.sim_s = self.world.time - self.t0
        return self.result

    def _event(self, kind: str, step: rc.Step, **kw) -> None:
        self.progress(Progress(kind, self._index, len(self.recipe.steps), step.path, step.name,
                               self.world.time - self.t0, **kw))

    def _run_with_retries(self, step: rc.Step) -> bool:
        attempt = 0
        top = step is self._top
        while True:
            attempt += 1
            if top:
                self._event("step", step, attempt=attempt)
            t0 = self.world.time
            label = f"{step.path} {step.name}"
            if self.log is not None:
                self.log.step_started(t0, label)
            self._chosen = []
            try:
                ok, reason, run = self._run(step)
            except ExpressionError as err:  # a condition with no value now (division by zero, ...)
                ok, reason, run = False, str(err), None
            res = StepResult(step.path, step.name, step.kind, ok, self.world.time - t0, reason, attempt, run,
                             [(arm, c.frame, c.index, c.turn_deg, c.margin) for arm, c in self._chosen],
                             time.perf_counter() - self._w0)
            self.result.steps.append(res)
            self._note_temperature()
            if self.log is not None:
                self.log.temperatures(self.result.temperatures)
                self.log.step_finished(self.world.time, label, ok, reason)
            if ok:
                if top:
                    self._event("done", step, duration_s=res.duration_s, attempt=attempt)
                return True
            self._event("fail", step, duration_s=res.duration_s, reason=reason, attempt=attempt)
            if attempt > step.retries or (run is not None and run.outcome.stop is Stop.COLLISION):
                self.result.ok = False
                self.result.stopped = True
                self.result.reason = f"step {step.path} '{step.name}' failed: {reason}"
                return False

    def _run(self, step: rc.Step) -> tuple[bool, str | None, RunResult | None]:
        if isinstance(step, rc.MoveStep):
            return self._move(step)
        if isinstance(step, rc.GripperStep):
            arm = self.world.arm_names.index(step.arm)
            why = self.world.gripper(arm, step.action, step.width, step.force, step.target)
            if why is None:
                self._gripped(step)
            return why is None, why, None
        if isinstance(step, rc.WaitStep):
            return self._wait(step)
        if isinstance(step, rc.CheckStep):
            env = self.env()
            if step.condition.evaluate(env):
                return True, None, None
            shown = ", ".join(f"{n} = {env[n]:.4g}" for n in sorted(step.condition.names))
            return False, f"'{step.condition}' does not hold ({shown})", None
        if isinstance(step, rc.RepeatStep):
            return self._repeat(step)
        if isinstance(step, rc.LocateStep):
            return self._locate(step)
        raise AssertionError(f"unknown step {step!r}")

    def _locate(self, step: rc.LocateStep) -> tuple[bool, str | None, None]:
        """Render the step's camera, fit the objects' shapes, and know them where they were found."""
        spec = self.recipe.scene.cameras[step.camera]
        rig = self.world.cameras
        if rig is not None and rig.periodic and step.camera in rig.names and rig.stopped is None:
            # the run's cameras (fondue run, not --no-cameras): this camera's images at the step too, for the log
            try:
                self.world.capture(step.camera)
            except FondueError:
                pass  # the renderer stopped: the rig has said so once; locating needs it not
        found, scene, frame, why = loc.locate(self.world, self.recipe.scene, spec, step.objects, self.poses())
        for est in found:
            self.result.located[est.name] = est.entry()
            if self.log is not None:
                err = (f", {est.position_error_m * 1e3:.1f} mm from the truth"
                       if est.position_error_m is not None else "")
                self.log.event(self.world.time, "locate",
                               f"{est.name} at [{', '.join(f'{x:.4f}' for x in est.position)}] m, yaw "
                               f"{math.degrees(est.yaw):.1f} deg{'' if est.yaw_observed else ' (not observable)'}, "
                               f"residual {est.residual_m * 1e3:.2f} mm, {est.pixels} pixels{err}",
                               step=f"{step.path} {step.name}")
                known = scene.objects[est.name]  # the pose later goals relative_to it use
                self.log.located(self.world.time, est.name, est.points, known.position, known.orientation)
        if why is not None:
            return False, "locate: " + why, None
        before = self.recipe.scene.objects
        for name, obj in scene.objects.items():  # the objects found and what moved with them
            old = before[name]
            moved = not (np.array_equal(old.position, obj.position)
                         and np.array_equal(old.orientation, obj.orientation))
            if name in self.known and (moved or name in step.objects):
                self.known[name] = (obj.position.copy(), obj.orientation.copy())
        self.recipe = dataclasses.replace(self.recipe, scene=scene)
        self._plans.clear()  # the kitchen as known changed
        return True, None, None

    def _move(self, step: rc.MoveStep) -> tuple[bool, str | None, RunResult | None]:
        starts = self.arm_poses()
        q_now = arm_joints(self.world)
        frames = dict(self.world.frames)
        choose = self._to_choose(step, starts)
        if choose:
            combos, why = self._score_candidates(step, choose, starts, q_now)
            if not combos:
                return False, why, None
            plan = None
            for combo in combos:
                frames = {**self.world.frames, **{c.frame: c.pose for c in combo}}
                plan, why = self._plan(step, starts, q_now, frames)
                if plan is not None:
                    break
            if plan is None:
                return False, why, None
            self.world.frames.update({c.frame: c.pose for c in combo})
            self._chosen = [(arm, c) for arm, c in zip(choose, combo)]
            for arm, c in self._chosen:
                self._event("grasp", step, note=f"arm '{arm}' takes {grasps.describe(c)} (margin {c.margin:.2f})")
        else:
            plan, why = self._plan(step, starts, q_now, frames)
            if plan is None:
                return False, why, None
        self.world.reaching = {(self.world.arm_names.index(arm), obj) for arm, obj in
                               reached_objects(plan.task, step.body) if arm in self.world.arm_names}
        sink = self.log.motion_sink(f"{step.path} {step.name}", plan) if self.log is not None else None
        if self.fidelity == "kinematic":
            run = follow_plan(plan, self.world, self.models, sink=sink, model_error=self.model_error)
        else:
            run = run_plan(plan, self.world, self.controller, models=self.models,
                           model_error=self.model_error, sink=sink, settle_time=0.05)
        self.result.events.extend(run.record.events)
        if run.stopped:
            return False, run.reason, run
        return True, None, run

    def _plan(self, step: rc.MoveStep, starts: dict[str, m.Pose], q_now: dict[str, np.ndarray],
              frames: dict[str, tuple[np.ndarray, np.ndarray]]) -> tuple[Plan | None, str | None]:
        """The step's whole-arm plan from the arms' joints now, with ``frames`` chosen (or
        None and why not)."""
        diags = Diagnostics(step.file)
        task = rc.motion_task(self.recipe, step, starts, self.poses(), diags, check_reach=True, frames=frames)
        if task is None:
            return None, "; ".join(d.message for d in diags.items[:3])
        task = _with_every_arm(task, starts, self.recipe.scene.bases)
        key = self._plan_key(step, q_now, frames)
        try:
            plan = self._plans.get(key)
            if plan is None:
                scene = kitchen_clearance(self.world, self.models, task, step.body, q_now,
                                          self.recipe.scene, self.poses())
                plan = self._plans[key] = feasible_plan(task, starts=q_now, fixed_starts=set(task.arms), scene=scene)
        except FondueError as err:
            return None, "cannot plan: " + "; ".join(d.message for d in err.diagnostics[:4])
        return plan, None

    def _to_choose(self, step: rc.MoveStep, starts: dict[str, m.Pose]) -> dict[str, str]:
        """arm -> ``object.frame`` for every arm whose goal is a frame with candidates that is
        to be chosen now: the object is in no hand, and the arm is not already at the frame's
        chosen pose (backing away from where it let go keeps the choice)."""
        held = {h.name for h in self.world.held.values()}
        out = {}
        for arm, frame in rc.goal_frames(step.body).items():
            if not rc.candidates_of(self.recipe, frame) or frame.split(".")[0] in held:
                continue
            if frame in self.world.frames and arm in starts:
                p = self._frame_position(frame)
                if np.linalg.norm(starts[arm].position - p) <= grasps.AT_FRAME_M:
                    continue
            out[arm] = frame
        return out

    def _frame_position(self, frame: str) -> np.ndarray:
        """Where ``object.frame`` is as the recipe knows it (its chosen candidate, if any)."""
        name, _, fname = frame.partition(".")
        p, q = self.poses()[name]
        fp, _ = self.world.frames.get(frame, self.recipe.scene.objects[name].frames[fname])
        return p + quat.to_matrix(q) @ fp

    def _score_candidates(self, step: rc.MoveStep, choose: dict[str, str], starts: dict[str, m.Pose],
                          q_now: dict[str, np.ndarray]) -> tuple[list[tuple[grasps.Candidate, ...]], str | None]:
        """The combinations of candidates to plan, best first (at most MAX_PLANNED), or none
        and why (grasps.py)."""
        per_arm = []
        for arm, frame in choose.items():
            poses = rc.candidates_of(self.recipe, frame)
            scored = []
            for index, pose in enumerate(poses):
                frames = {**self.world.frames, frame: pose}
                diags = Diagnostics(step.file)
                task = rc.motion_task(self.recipe, step, starts, self.poses(), diags, check_reach=True,
                                      frames=frames)
                scene = None
                if task is not None:
                    task = _with_every_arm(task, starts, self.recipe.scene.bases)
                    scene = kitchen_clearance(self.world, self.models, task, step.body, q_now,
                                          self.recipe.scene, self.poses())
                scored.append(grasps.score(frame, index, pose, poses[0], arm, task, diags, self.models,
                                           q_now, scene))
            self.candidates.append((step.path, arm, scored))
            good = grasps.ranked(scored)
            if not good:
                shown = "; ".join(f"{grasps.describe(c)}: {c.reason}" for c in scored[:3])
                return [], f"arm '{arm}' can take none of the {len(scored)} candidates of {frame} ({shown})"
            per_arm.append(good)
        combos = sorted(itertools.product(*per_arm), key=lambda cs: max(grasps.rank_key(c) for c in cs))
        return combos[:grasps.MAX_PLANNED], None

    def _plan_key(self, step: rc.MoveStep, q_now: dict[str, np.ndarray],
                  frames: dict[str, tuple[np.ndarray, np.ndarray]]) -> tuple:
        """What a motion's plan depends on: the step, where the arms are (to 1e-5 rad) and
        where the objects are and what the hands hold (to 0.01 mm). A repeated step from the
        same place in the same kitchen (a stirring round) reuses its plan: its start differs
        from the arms' by the tracking error, which the move to the start takes up."""
        arms = tuple((name, tuple(np.round(q, 5))) for name, q in sorted(q_now.items()))
        objects = tuple((name, tuple(np.round(p, 5)), tuple(np.round(q, 5)))
                        for name, (p, q) in sorted(self.poses().items()))
        held = tuple(sorted((i, h.name) for i, h in self.world.held.items()))
        chosen = tuple((name, tuple(np.round(p, 5)), tuple(np.round(q, 5))) for name, (p, q) in sorted(frames.items()))
        return (step.path, arms, objects, held, chosen)

    def _wait(self, step: rc.WaitStep) -> tuple[bool, str | None, None]:
        until, timeout = step.until, step.timeout
        t0 = self.world.time
        gauge = Gauge(until)
        gauge.start(self.env())
        while not until.evaluate(self.env()):
            waited = self.world.time - t0
            if waited >= timeout:
                env = self.env()
                shown = ", ".join(f"{n} = {env[n]:.4g}" for n in sorted(until.names))
                return False, f"'{until}' did not hold within {timeout:g} s ({shown})", None
            pouring = any(self.world.state.contents.get(h.name) for h in self.world.held.values())
            dt = POUR_STEP_S if pouring else WAIT_STEP_S
            self.world.fast_forward(min(dt, timeout - waited))
            self._note_temperature()
            frac, a, b = gauge.read(self.env())
            self._event("wait", step, fraction=frac, value=a, target=b, quantity=gauge.quantity,
                        waited_s=self.world.time - t0, timeout_s=timeout)
        return True, None, None

    def _repeat(self, step: rc.RepeatStep) -> tuple[bool, str | None, None]:
        t0 = self.world.time
        rounds = 0
        gauge = Gauge(step.until)
        gauge.start(self.env())
        while True:
            for sub in step.steps:
                if not self._run_with_retries(sub):
                    return False, self.result.reason, None
                self.result.stopped = False  # the repeat decides
            rounds += 1
            frac, a, b = gauge.read(self.env()) if gauge else (None, None, None)
            self._event("round", step, rounds=rounds, times=step.times, fraction=frac, value=a, target=b,
                        quantity=gauge.quantity, waited_s=self.world.time - t0, timeout_s=step.timeout)
            if step.until is not None and step.until.evaluate(self.env()):
                return True, None, None
            if step.times is not None and rounds >= step.times:
                if step.until is None:
                    return True, None, None
                return False, f"'{step.until}' did not hold after {rounds} rounds", None
            if step.timeout is not None and self.world.time - t0 >= step.timeout:
                return False, f"'{step.until}' did not hold within {step.timeout:g} s ({rounds} rounds)", None


def _placeholder_task(recipe: rc.Recipe) -> m.Task:
    """A task with the scene's arms at their bases (for the controllers' models)."""
    arms = {}
    for name, (p, q) in recipe.scene.bases.items():
        home = m.Pose(p, q, np.zeros(3), np.zeros(3))
        arms[name] = m.Arm(name, "panda", np.asarray(p, float), np.asarray(q, float), home, None, home)
    return m.Task("", recipe.name, 1.0, 0.001, "double_integrator", 0.01, 1e-6, arms, (), m.Tracking(), {})


def _with_every_arm(task: m.Task, starts: dict[str, m.Pose], bases: dict) -> m.Task:
    """The step's task with every arm of the scene, those it does not move holding still."""
    arms = {}
    for name, (base_p, base_q) in bases.items():
        if name in task.arms:
            arms[name] = task.arms[name]
        else:
            pose = starts[name]
            arms[name] = m.Arm(name, "panda", np.asarray(base_p, float), np.asarray(base_q, float),
                               pose, pose, pose)
    return dataclasses.replace(task, arms=arms)
