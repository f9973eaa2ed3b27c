"""What the collision model answers: pairs of bodies and their signed distances.

* :class:`Pair`: two bodies by name; :class:`Exclusion`: a pair that is not checked, and why;
* :class:`Closest`: at one configuration, the closest pair with its witness points and normal;
* :class:`Linearization`: at one configuration, the pairs closer than a threshold and
  ``∂d/∂q`` of each;
* :class:`Sweep`: over a trajectory, every checked pair's distance at every sample.

The model that computes them is :class:`~fondue_cli.robot.collision.CollisionModel`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Pair:
    """Two bodies, by name (``a`` comes first in :attr:`CollisionModel.bodies`)."""

    a: str
    b: str

    def __str__(self) -> str:
        return f"{self.a} – {self.b}"


@dataclass(frozen=True)
class Exclusion:
    """A pair that is not checked, and why."""

    pair: Pair
    reason: str


@dataclass(frozen=True)
class Closest:
    """The closest checked pair: signed distance, witness points (world) on a and b, and the
    unit normal from a to b (``point_b − point_a = distance · normal``)."""

    distance: float
    pair: Pair
    point_a: np.ndarray
    point_b: np.ndarray
    normal: np.ndarray


@dataclass(frozen=True)
class Linearization:
    """The pairs closer than a threshold and ``∂d/∂q`` of each (see
    :mod:`fondue_cli.robot.collision`'s docstring).

    ``jacobian`` (m, 7 · len(arms)): arm blocks of 7 columns in ``arms`` order;
    :meth:`of` gives one arm's block. ``index`` are the pairs' indices in
    :attr:`CollisionModel.pairs`.
    """

    arms: tuple[str, ...]
    pairs: tuple[Pair, ...]
    index: np.ndarray
    distance: np.ndarray
    jacobian: np.ndarray
    points_a: np.ndarray
    points_b: np.ndarray
    normals: np.ndarray

    def of(self, arm: str) -> np.ndarray:
        """``∂d/∂q_arm`` (m, 7)."""
        k = self.arms.index(arm)
        return self.jacobian[:, 7 * k:7 * k + 7]


@dataclass(frozen=True)
class Sweep:
    """Distances over a trajectory of N samples (see :meth:`CollisionModel.sweep`).

    ``distances`` (N, P): per sample and checked pair, exact where below ``threshold``,
    otherwise a lower bound at or above it. ``min_distance`` (N,) and ``closest`` (N,) are
    each sample's smallest distance and the index of its pair; ``minimum`` at ``sample`` for
    ``pair`` the overall smallest. ``exact`` counts the shape pairs × samples computed exactly
    by each narrow phase (``capsule-capsule``, ``capsule-box``, ``capsule-cylinder``,
    ``coal``) out of ``shape_pairs`` (all shape pairs × samples).
    """

    pairs: tuple[Pair, ...]
    threshold: float
    distances: np.ndarray
    min_distance: np.ndarray
    closest: np.ndarray
    minimum: float
    sample: int
    pair: Pair
    exact: dict[str, int]
    shape_pairs: int
