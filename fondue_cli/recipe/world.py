"""What the simulation knows beyond the arms: grasps, pouring, the pot's heat, waiting.

:class:`RecipeWorld` is the PyBullet backend of :mod:`fondue_cli.backends.sim` with the
scene of a recipe in it and the physics a fondue needs:

* **grasps**: closing the fingers on an object's grasp frame holds it only if both fingers
  end in contact with that object and the tool frame is within 2 cm and 15 degrees of the
  grasp frame; otherwise the grasp fails, with what was wrong. A round object (a cylinder
  without parts: the bottle) is the same turned about its axis, so its grasp frame is compared
  turned by the ``ψ*`` about the object's axis ``R_o e_z`` that brings it nearest the tool:
  with ``M = R_f Rᵀ R_o`` (``R`` the tool's rotation, ``R_o`` the object's, ``R_f`` the frame's
  in the object), ``tr(M R_z(ψ))`` is largest at ``ψ* = atan2(M₀₁ − M₁₀, M₀₀ + M₁₁)``, the
  frame then at ``(p_o + R_o R_z(ψ*) p_f, R_o R_z(ψ*) R_f)``. A held object moves with the
  hand (a kinematic attachment: its mass is not felt by the arm, which is a simplification
  the real robot's load setting covers). Contacts of the fingers with movable objects, and
  of a held object with anything, are part of handling and not collisions.
* **pouring**: a held object with contents pours when its mouth points downwards (its z
  axis tilted more than 90 degrees from vertical): into a container whose opening is under
  the mouth (within the container's radius, below the mouth), at a rate growing with the tilt
  (:data:`POUR_RATES` at 20 degrees beyond horizontal); anywhere else it spills (counted).
* **heat**: each thermal-model sensor's pot follows :class:`~fondue_cli.sensors.thermal.
  PotThermalModel`, heated while it stands on its burner; what is poured in mixes in.
* **waiting**: :meth:`fast_forward` lets simulated time pass with the arms still, without
  stepping the physics (the arms are frozen where they are), so a ten-minute heating costs
  milliseconds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from fondue_cli.backends.base import Contact, RobotState
from fondue_cli.backends.sim import (
    ARM_JOINTS,
    FINGER_JOINTS,
    TCP_LINK,
    ArmSpec,
    SimBackend,
    pb,  # PyBullet, imported without its banner (fondue_cli.backends)
)
from fondue_cli.geometry import quaternion as quat
from fondue_cli.recipe import thermometer as th
from fondue_cli.robot import panda
from fondue_cli.sensors.thermal import Content, PotThermalModel
from fondue_cli.task.scene import Scene, world_objects

GRASP_POSITION_TOLERANCE = 0.02  # m
GRASP_ANGLE_TOLERANCE = math.radians(15.0)
POUR_RATES = {"wine_ml": 60.0, "cheese_g": 250.0}  # per second at full flow
FULL_FLOW_TILT = math.radians(110.0)  # z axis this far from vertical: full flow
POUR_TILT = math.radians(90.0)  # beyond this the mouth points down
FINGER_LINKS = (10, 11)
GRIPPER_SECONDS = 0.4  # a gripper action takes this long


@dataclass
class Held:
    """An object in a hand: its pose in the tool frame."""

    arm: int
    name: str
    p: np.ndarray  # (3,) object origin in the tool frame
    R: np.ndarray  # (3, 3) object axes in the tool frame
    #: R as a unit quaternion (w, x, y, z), for the per-step carry
    q: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        self.q = quat.from_matrix(self.R)


@dataclass
class WorldState:
    """The world's quantities: contents of every object, spills, heat models."""

    contents: dict[str, dict[str, float]] = field(default_factory=dict)
    spilled: dict[str, float] = field(default_factory=dict)
    pots: dict[str, PotThermalModel] = field(default_factory=dict)  # sensor -> model
    max_temperature: dict[str, float] = field(default_factory=dict)


class RecipeWorld(SimBackend):
    """The PyBullet backend with a recipe's scene, grasps, pouring and heat."""

    def __init__(self, scene: Scene, env: dict[str, float], dt: float = 1e-3, gui: bool = False,
                 model_error: float = 0.0, seed: int = 0) -> None:
        self.scene = scene
        specs = [ArmSpec(name, p, q) for name, (p, q) in scene.bases.items()]
        objs = [o for n, o in world_objects(scene).items() if "." not in n]
        super().__init__(specs, dt=dt, objects=objs, gui=gui, model_error=model_error, seed=seed)
        self.bodies = {name: body for body, name in self.objects.items()}
        self.poses = {n: (o.position.copy(), o.orientation.copy()) for n, o in
                      ((o.name, o) for o in objs)}
        self.movable = {n for n, o in scene.objects.items() if o.mass > 0}
        self.held: dict[int, Held] = {}
        #: frames chosen among an object's candidates (``object.frame`` -> pose in the
        #: object frame): a grasp checks the hand against the chosen one
        self.frames: dict[str, tuple[np.ndarray, np.ndarray]] = {}
        #: (arm index, object) whose contact with that arm's hand and fingers the motion now
        #: running may make (it reaches for the object): the clearance watch leaves it out
        self.reaching: set[tuple[int, str]] = set()
        self.state = WorldState()
        for n, o in scene.objects.items():
            self.state.contents[n] = {k: float(e.evaluate(env)) for k, e in o.contents.items()}
        for sname, s in scene.sensors.items():
            if s.model is not None:
                pot = PotThermalModel(
                    burner_power=s.params.get("power_w", 1000.0),
                    efficiency=s.params.get("efficiency", 0.5),
                    loss=s.params.get("loss_w_per_k", 3.0),
                    ambient=s.params.get("ambient_c", 20.0),
                    temperature=s.params.get("ambient_c", 20.0))
                self.state.pots[sname] = pot
                self.state.max_temperature[sname] = pot.temperature
                self._add_contents(pot, self.state.contents.get(s.model, {}))
        self.thermometers: dict[str, th.Thermometer] = {}
        self._time_offset = 0.0
        #: kitchen time that passed without physics (waits, :meth:`fast_forward`), s
        self.fast_forwarded_s = 0.0
        #: physics steps simulated (motions and gripper actions)
        self.physics_steps = 0
        #: control periods passed in kinematic runs (:meth:`coast`: no physics)
        self.kinematic_steps = 0
        self.finger_target = [panda.FINGER_MAX for _ in self.arms]

    def _add_object(self, obj) -> int:
        """A scene object as a static body: its shape and its ``parts`` (a handle, a neck)."""
        spec = self.scene.objects.get(obj.name)
        if spec is None or not spec.parts:
            return super()._add_object(obj)
        shapes = [(obj.shape, np.zeros(3), np.array([1.0, 0, 0, 0]))] + list(spec.parts)
        kw: dict[str, list] = dict(shapeTypes=[], radii=[], halfExtents=[], lengths=[], collisionFramePositions=[],
                  collisionFrameOrientations=[])
        for shape, p, q in shapes:
            kind = shape["type"]
            kw["shapeTypes"].append({"sphere": pb.GEOM_SPHERE, "box": pb.GEOM_BOX,
                                     "cylinder": pb.GEOM_CYLINDER}[kind])
            kw["radii"].append(float(shape.get("radius", 0.0)))
            kw["halfExtents"].append([0.5 * float(x) for x in shape["size"]] if kind == "box" else [0.0] * 3)
            kw["lengths"].append(float(shape.get("height", 0.0)))
            kw["collisionFramePositions"].append([float(x) for x in p])
            kw["collisionFrameOrientations"].append([float(x) for x in quat.to_xyzw(q)])
        col = pb.createCollisionShapeArray(physicsClientId=self.cid, **kw)
        body = pb.createMultiBody(0.0, col, -1, list(map(float, obj.position)),
                                  list(map(float, quat.to_xyzw(obj.orientation))), physicsClientId=self.cid)
        self.body_names[body] = f"object '{obj.name}'"
        return body

    # ------------------------------------------------------------------ time

    @property
    def time(self) -> float:
        return self._t + self._time_offset

    def read(self, arm: int, state) -> None:
        super().read(arm, state)
        state.t = self.time  # the recipe's clock: physics time plus what waits skipped

    def step(self) -> None:
        super().step()
        self.physics_steps += 1
        self._after_step(self.dt)

    def _after_step(self, dt: float) -> None:
        for held in self.held.values():
            self._carry(held)
        self._pour(dt)
        self._heat(dt)

    def coast(self, steps: int) -> None:
        """A kinematic run's time step: ``steps`` periods pass with the arms where they were
        placed; what they hold is carried there, pouring and heat go on (no physics step)."""
        super().coast(steps)
        self.kinematic_steps += int(steps)
        self._after_step(steps * self.dt)

    def fast_forward(self, seconds: float) -> None:
        """Let ``seconds`` of simulated time pass with the arms frozen (no physics steps)."""
        self._time_offset += seconds
        self.fast_forwarded_s += seconds
        self._pour(seconds)
        self._heat(seconds)

    # ------------------------------------------------------------------ sensors and quantities

    def use_thermometers(self, kind: str = "model") -> None:
        """How sensors are read: ``model`` (the heat model), ``firmware`` (the heat model through
        the simulated probe and its real firmware), or a serial port for every sensor; a scene
        sensor with ``port:`` is always read there. See :mod:`fondue_cli.recipe.thermometer`."""
        self.close_thermometers()
        for sname, s in self.scene.sensors.items():
            if s.port is not None:
                self.thermometers[sname] = th.SerialThermometer(s.port)
            elif kind == "model":
                self.thermometers[sname] = th.ModelThermometer(self.state.pots[sname])
            elif kind == "firmware":
                self.thermometers[sname] = th.FirmwareThermometer(self.state.pots[sname])
            else:
                self.thermometers[sname] = th.SerialThermometer(kind)

    def close_thermometers(self) -> None:
        for t in self.thermometers.values():
            t.close()
        self.thermometers = {}

    def close(self) -> None:
        try:
            self.close_thermometers()
        finally:
            super().close()

    def quantities(self) -> dict[str, float]:
        """Every name a recipe's condition may read, now (sensors read as configured)."""
        out: dict[str, float] = {}
        for sname, pot in self.state.pots.items():
            t = self.thermometers.get(sname)
            out[sname] = t.read() if t is not None else pot.temperature
        for name in self.scene.objects:
            c = self.state.contents.get(name, {})
            out[f"{name}.wine_ml"] = c.get("wine_ml", 0.0)
            out[f"{name}.cheese_g"] = c.get("cheese_g", 0.0)
        return out

    # ------------------------------------------------------------------ hands

    def tool_pose(self, arm: int) -> tuple[np.ndarray, np.ndarray]:
        """The tool frame of arm ``arm`` in the world (position, rotation matrix)."""
        ls = pb.getLinkState(self.arms[arm].body, TCP_LINK, computeForwardKinematics=True,
                             physicsClientId=self.cid)
        return np.array(ls[4]), quat.to_matrix(quat.from_xyzw(ls[5]))

    def gripper(self, arm: int, action: str, width: float | None = None, force: float | None = None,
                target: str | None = None) -> str | None:
        """Open, close, grasp or release; None when it worked, else why it did not."""
        a = self.arms[arm]
        if action in ("open", "release"):
            held = self.held.pop(arm, None)
            self._move_fingers(arm, panda.FINGER_MAX, 100.0)
            if held is not None:
                self._set_collisions(arm, held.name, True)
            return None
        if action == "close":
            self._move_fingers(arm, 0.5 * (width or 0.0), force or 20.0)
            return None
        # grasp: the hand must be at the frame, then both fingers must end on the object
        assert target is not None  # the recipe reader requires a grasp's target
        obj = target.split(".")[0]
        if arm in self.held:
            return f"arm '{a.name}' already holds '{self.held[arm].name}'"
        if any(h.name == obj for h in self.held.values()):
            return f"'{obj}' is already in the other hand"
        p, R = self.tool_pose(arm)
        fp, fR = self.grasp_frame_pose(target, R)
        dist = float(np.linalg.norm(p - fp))
        ang = float(quat.angle_between(quat.from_matrix(R), quat.from_matrix(fR)))
        if dist > GRASP_POSITION_TOLERANCE or ang > GRASP_ANGLE_TOLERANCE:
            self._move_fingers(arm, 0.0, force or 40.0)
            return (f"the hand of arm '{a.name}' closed {dist * 100:.1f} cm and {math.degrees(ang):.0f} "
                    f"degrees from {target} (at most {GRASP_POSITION_TOLERANCE * 100:.0f} cm and "
                    f"{math.degrees(GRASP_ANGLE_TOLERANCE):.0f} degrees): the object is not where the "
                    "grasp expects it")
        body = self.bodies.get(obj)
        self._move_fingers(arm, 0.0, force or 40.0)
        touching = set()
        if body is not None:
            for link in FINGER_LINKS:
                if pb.getContactPoints(bodyA=a.body, bodyB=body, linkIndexA=link, physicsClientId=self.cid):
                    touching.add(link)
        if len(touching) < 2:
            self._move_fingers(arm, panda.FINGER_MAX, 100.0)
            return (f"the fingers of arm '{a.name}' closed on nothing at {target} "
                    f"({len(touching)} of 2 fingers touch '{obj}'): a missed grasp")
        op, oq = self.poses[obj]
        Ro = quat.to_matrix(oq)
        self.held[arm] = Held(arm, obj, R.T @ (op - p), R.T @ Ro)
        self._set_collisions(arm, obj, False)
        return None

    def frame_pose(self, target: str) -> tuple[np.ndarray, np.ndarray]:
        """World pose (position, rotation matrix) of an object or ``object.frame`` now."""
        name, _, frame = target.partition(".")
        p, q = self.poses[name]
        R = quat.to_matrix(q)
        if not frame:
            return p.copy(), R
        fp, fq = self.frames.get(target, self.scene.objects[name].frames[frame])
        return p + R @ fp, R @ quat.to_matrix(fq)

    def grasp_frame_pose(self, target: str, R_tool: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """World pose of the grasp frame ``object.frame`` that a tool turned ``R_tool`` is
        judged against: :meth:`frame_pose`, or for a round object (a cylinder without parts)
        that frame turned about the object's axis nearest to ``R_tool`` (module docstring)."""
        name, _, frame = target.partition(".")
        spec = self.scene.objects.get(name)
        if not frame or spec is None or (spec.shape or {}).get("type") != "cylinder" or spec.parts:
            return self.frame_pose(target)
        p, q = self.poses[name]
        Ro = quat.to_matrix(q)
        fp, fq = self.frames.get(target, spec.frames[frame])
        Rf = quat.to_matrix(fq)
        M = Rf @ R_tool.T @ Ro
        psi = math.atan2(M[0, 1] - M[1, 0], M[0, 0] + M[1, 1])
        c, s = math.cos(psi), math.sin(psi)
        Rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        return p + Ro @ Rz @ np.asarray(fp, float), Ro @ Rz @ Rf

    def _move_fingers(self, arm: int, target: float, force: float) -> None:
        """Drive both fingers to ``target`` (m each) for GRIPPER_SECONDS with the arm frozen."""
        a = self.arms[arm]
        self.finger_target[arm] = target
        pb.setJointMotorControlArray(a.body, FINGER_JOINTS, pb.POSITION_CONTROL,
                                     targetPositions=[target, target], forces=[force, force],
                                     physicsClientId=self.cid)
        qs = [np.array([s[0] for s in pb.getJointStates(x.body, ARM_JOINTS, physicsClientId=self.cid)])
              for x in self.arms]
        for _ in range(int(round(GRIPPER_SECONDS / self.dt))):
            if self.cameras is not None:  # these steps are not step(): feed the cameras here
                self.cameras.tick(self.time)
            for x, q in zip(self.arms, qs):  # the arms stay exactly where they are
                for j in range(7):
                    pb.resetJointState(x.body, j, float(q[j]), 0.0, physicsClientId=self.cid)
                x.tau[:] = 0.0
            pb.setJointMotorControlArray(a.body, ARM_JOINTS, pb.VELOCITY_CONTROL, forces=[0.0] * 7,
                                         physicsClientId=self.cid)
            pb.stepSimulation(physicsClientId=self.cid)
            self.physics_steps += 1
            self._time_offset += self.dt
            self._after_step(self.dt)

    def _ignored(self, arm: int, other: int, link: int) -> bool:
        """The clearance watch leaves out, beside the base on the table, an object in this
        arm's hand (it touches it everywhere) and the hand and fingers (links from the flange
        on, 7+) with an object the motion reaches for."""
        if super()._ignored(arm, other, link):
            return True
        name = self.objects.get(other)
        if name is None:
            return False
        held = self.held.get(arm)
        return (held is not None and held.name == name) or (link >= 7 and (arm, name) in self.reaching)

    def _set_collisions(self, arm: int, obj: str, enable: bool) -> None:
        body = self.bodies.get(obj)
        if body is None:
            return
        a = self.arms[arm]
        for link in range(-1, pb.getNumJoints(a.body, physicsClientId=self.cid)):
            pb.setCollisionFilterPair(a.body, body, link, -1, int(enable), physicsClientId=self.cid)

    def _carry(self, held: Held) -> None:
        r"""The held object's pose from the tool's (p, q) each step:
        p_o = p + rotate(q, p_h), q_o = q ⊗ q_h (w ≥ 0), in quaternions (no rotation
        matrices: fewer conversions per step)."""
        ls = pb.getLinkState(self.arms[held.arm].body, TCP_LINK, computeForwardKinematics=True,
                             physicsClientId=self.cid)
        q = quat.from_xyzw(ls[5])
        op = np.asarray(ls[4]) + quat.rotate(q, held.p)
        oq = quat.multiply(q, held.q)
        if oq[0] < 0.0:
            oq = -oq
        self.poses[held.name] = (op, oq)
        body = self.bodies.get(held.name)
        if body is not None:
            pb.resetBasePositionAndOrientation(body, op.tolist(), quat.to_xyzw(oq).tolist(),
                                               physicsClientId=self.cid)

    def contact(self) -> Contact | None:
        held = {self.bodies.get(h.name) for h in self.held.values()}
        movable = {self.bodies.get(n) for n in self.movable}
        for a in self.arms:
            for c in pb.getContactPoints(bodyA=a.body, physicsClientId=self.cid):
                if c[8] >= 0.0:
                    continue
                other, link = c[2], c[3]
                if other in held or (link in FINGER_LINKS and other in movable):
                    continue  # handling, not a collision
                name = self.body_names.get(other, f"body {other}")
                return Contact(self.time, a.name, a.link_names.get(link, str(link)), name,
                               tuple(float(x) for x in c[5]), float(-c[8]))
        return None

    # ------------------------------------------------------------------ pouring and heat

    def _containers(self) -> list[tuple[str, np.ndarray, float]]:
        """(name, opening position, radius) of every object with an `opening` frame."""
        out = []
        for name, spec in self.scene.objects.items():
            if "opening" in spec.frames:
                p, _ = self.frame_pose(f"{name}.opening")
                r = (spec.shape or {}).get("radius", 0.05) if spec.shape else 0.05
                if spec.shape and spec.shape["type"] == "box":
                    r = 0.5 * float(min(spec.shape["size"][:2]))
                out.append((name, p, float(r)))
        return out

    def _pour(self, dt: float) -> None:
        for held in self.held.values():
            contents = self.state.contents.get(held.name, {})
            if not any(v > 0 for v in contents.values()):
                continue
            _, Ro = self.frame_pose(held.name)
            tilt = math.acos(max(-1.0, min(1.0, float(Ro[2, 2]))))
            if tilt <= POUR_TILT:
                continue
            flow = min(1.0, (tilt - POUR_TILT) / (FULL_FLOW_TILT - POUR_TILT))
            spec = self.scene.objects[held.name]
            mouth = self.frame_pose(f"{held.name}.mouth")[0] if "mouth" in spec.frames else self.poses[held.name][0]
            into = None
            for cname, opening, radius in self._containers():
                if cname == held.name:
                    continue
                d = mouth[:2] - opening[:2]
                if float(np.hypot(*d)) <= radius and mouth[2] >= opening[2] - 0.02:
                    into = cname
                    break
            for kind, left in contents.items():
                amount = min(left, POUR_RATES.get(kind, 50.0) * flow * dt)
                if amount <= 0:
                    continue
                contents[kind] = left - amount
                if into is None:
                    self.state.spilled[kind] = self.state.spilled.get(kind, 0.0) + amount
                    continue
                dest = self.state.contents.setdefault(into, {})
                dest[kind] = dest.get(kind, 0.0) + amount
                for sname, s in self.scene.sensors.items():
                    if s.model == into and sname in self.state.pots:
                        self._add_contents(self.state.pots[sname], {kind: amount})

    @staticmethod
    def _add_contents(pot: PotThermalModel, amounts: dict[str, float]) -> None:
        if amounts.get("wine_ml", 0.0) > 0:
            pot.add_wine(amounts["wine_ml"] / 1000.0)
        if amounts.get("cheese_g", 0.0) > 0:
            pot.add_cheese(amounts["cheese_g"] / 1000.0)

    def _heat(self, dt: float) -> None:
        for sname, pot in self.state.pots.items():
            s = self.scene.sensors[sname]
            pot.on_burner = s.burner is not None and s.model is not None and self._on(s.model, s.burner)
            pot.advance(dt)
            self.state.max_temperature[sname] = max(self.state.max_temperature[sname], pot.temperature)

    def _on(self, obj: str, support: str) -> bool:
        """Whether ``obj`` stands on ``support`` (within its radius, bottom on its top)."""
        po, _ = self.poses[obj]
        ps, _ = self.poses[support]
        so, ss = self.scene.objects[obj].shape or {}, self.scene.objects[support].shape or {}
        radius = ss.get("radius", 0.1)
        bottom = po[2] - 0.5 * so.get("height", 0.0)
        top = ps[2] + 0.5 * ss.get("height", 0.0)
        return float(np.hypot(*(po[:2] - ps[:2]))) <= radius and abs(bottom - top) < 0.02


def snapshot(world: RecipeWorld) -> dict:
    """Everything needed to resume a recipe in a fresh world (JSON-able)."""
    arms = {}

    st = RobotState()
    for i, name in enumerate(world.arm_names):
        world.read(i, st)
        arms[name] = {"q": st.q.tolist(), "fingers": world.finger_target[i]}
    return {
        "time": world.time,
        "arms": arms,
        "objects": {n: {"position": p.tolist(), "orientation": q.tolist()} for n, (p, q) in world.poses.items()},
        "held": {world.arm_names[h.arm]: {"object": h.name, "p": h.p.tolist(), "R": h.R.tolist()}
                 for h in world.held.values()},
        "contents": world.state.contents,
        "spilled": world.state.spilled,
        "frames": {n: {"position": p.tolist(), "orientation": q.tolist()} for n, (p, q) in world.frames.items()},
        "pots": {n: {"temperature": p.temperature, "contents": {k: [c.mass, c.c] for k, c in p.contents.items()}}
                 for n, p in world.state.pots.items()},
    }


def restore(world: RecipeWorld, snap: dict) -> None:
    """Put a fresh world into the state of :func:`snapshot`."""
    for i, name in enumerate(world.arm_names):
        a = snap["arms"][name]
        world.reset(i, np.array(a["q"], float))
        world._move_fingers(i, float(a["fingers"]), 40.0)
    for name, o in snap["objects"].items():
        p, q = np.array(o["position"]), np.array(o["orientation"])
        world.poses[name] = (p, q)
        body = world.bodies.get(name)
        if body is not None:
            pb.resetBasePositionAndOrientation(body, p.tolist(), quat.to_xyzw(q).tolist(), physicsClientId=world.cid)
    for arm_name, h in snap["held"].items():
        i = world.arm_names.index(arm_name)
        world.held[i] = Held(i, h["object"], np.array(h["p"]), np.array(h["R"]))
        world._set_collisions(i, h["object"], False)
    world.state.contents = {k: dict(v) for k, v in snap["contents"].items()}
    world.state.spilled = dict(snap["spilled"])
    world.frames = {n: (np.array(f["position"], float), np.array(f["orientation"], float))
                    for n, f in snap.get("frames", {}).items()}  # chosen candidates (a state written before: none)
    for n, pd in snap["pots"].items():
        pot = world.state.pots[n]
        pot.temperature = pd["temperature"]
        pot.contents = {k: Content(m, c) for k, (m, c) in pd["contents"].items()}
        world.state.max_temperature[n] = max(world.state.max_temperature[n], pot.temperature)
    world._time_offset = float(snap["time"]) - world._t
