"""``--model-error``: how wrong the controller's model and how imperfect the joints are.

Accuracy claims made with the exact model only show that the arithmetic is right. With a
level ε (e.g. 0.1):

* :func:`perturb_inertias` — the controller's model gets every link's mass and rotational
  inertia scaled by ``1 ± ε`` (signs drawn per link and per quantity from ``seed``; centres of
  mass unchanged), so M, h, g, Λ, μ, p all differ from the simulator's;
* :class:`JointDisturbance` — the simulator adds joint friction (viscous ``ε · 1 N m s/rad``
  and Coulomb ``ε · 5 N m`` on joints 1–4, ``ε · 1 N m`` on joints 5–7, smoothed over
  0.01 rad/s) and Gaussian torque noise (standard deviation ``ε · 0.5 N m`` on joints 1–4,
  ``ε · 0.1 N m`` on 5–7) to every applied torque. At ε = 0.1 that is 0.5 N m of Coulomb
  friction and 0.05 N m of noise on the big joints, the order of a real Panda's.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from fondue_cli.robot.model import PandaModel

_BIG = np.array([1, 1, 1, 1, 0, 0, 0], bool)


def perturb_inertias(model: PandaModel, level: float, seed: int = 0) -> PandaModel:
    """Scale the masses and inertias of ``model`` (in place) by 1 ± level; returns it."""
    if level <= 0.0:
        return model
    rng = np.random.default_rng(seed)
    pm = model.model
    for i in range(1, len(pm.inertias)):
        Y = pm.inertias[i]
        sm, si = rng.choice([-1.0, 1.0], size=2)
        pm.inertias[i] = pin.Inertia(Y.mass * (1.0 + sm * level), Y.lever.copy(),
                                     Y.inertia * (1.0 + si * level))
    return model


class JointDisturbance:
    """Friction and torque noise of the simulated joints (see the module docstring)."""

    def __init__(self, level: float, seed: int = 0, block: int = 1000) -> None:
        self.level = float(level)
        self.viscous = np.full(7, 1.0 * level)
        self.coulomb = np.where(_BIG, 5.0, 1.0) * level
        self.noise_std = np.where(_BIG, 0.5, 0.1) * level
        self.rng = np.random.default_rng(seed + 1)
        self.block = block
        self._noise = np.zeros((block, 7))
        self._i = block
        self.out = np.zeros(7)

    def torque(self, dq: np.ndarray) -> np.ndarray:
        """The disturbance torque (7,) for this step (friction opposes q̇)."""
        if self.level <= 0.0:
            self.out[:] = 0.0
            return self.out
        if self._i >= self.block:
            self._noise = self.rng.standard_normal((self.block, 7)) * self.noise_std
            self._i = 0
        out = self.out
        np.multiply(dq, 100.0, out=out)
        np.tanh(out, out=out)
        out *= -self.coulomb
        out -= self.viscous * dq
        out += self._noise[self._i]
        self._i += 1
        return out
