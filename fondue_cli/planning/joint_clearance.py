"""The clearance rows of the joint-space SQP: distances linearised in the joints.

At the knots and at watched samples between them, every pair closer than
``d_min + ACTIVATION`` gives a row ``d + Σ_a ∇_a dᵀ δq_a ≥ d_min`` (:class:`ClearanceRow`),
from the collision model's linearisation (:class:`ClearanceModel`); within a run of
consecutive instants near the clearance only some are kept (:data:`ROW_STRIDE`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from fondue_cli.planning.joint_samples import Arm, sample_configurations


@dataclass(frozen=True)
class ClearanceRow:
    """A linearised distance at sample ``s``: ``d + Σ_arm grad[arm] · δq_arm ≥ d_min``."""

    s: int
    distance: float
    gradients: dict[str, np.ndarray]  # arm -> (7,) ∂d/∂q
    pair: tuple[str, str]


class ClearanceModel(Protocol):
    """What the joint planner needs of the collision model."""

    def sample_distances(self, q: dict[str, np.ndarray]) -> tuple[np.ndarray, list[tuple[str, str]]]:
        """Per configuration (rows of the (N, 7) arrays) the smallest distance (N,) (m) and
        its pair of body names."""
        ...

    def linearise(self, q: dict[str, np.ndarray], threshold: float) -> list[tuple[tuple[str, str], float,
                                                                                    dict[str, np.ndarray]]]:
        """At one configuration per arm ((7,) each): every pair closer than ``threshold``:
        (pair, distance, {arm: ∂d/∂q (7,)})."""
        ...


#: Pairs closer than d_min + this get linearised rows (m).
ACTIVATION = 0.005


def clearance_rows_at(arms: list[Arm], model: ClearanceModel | None, d_min: float,
                      watch: set[int]) -> list[ClearanceRow]:
    """Linearised clearance rows at the knots and the watched samples, for every pair closer
    than d_min + ACTIVATION."""
    if model is None:
        return []
    D, K = arms[0].path.D, arms[0].path.K
    which = np.union1d(np.arange(K) * D, np.fromiter(watch, int, len(watch))).astype(int)
    q = sample_configurations(arms, which)
    d, _ = model.sample_distances(q)
    out = []
    for i in _thin(np.flatnonzero(d < d_min + ACTIVATION), d):
        qi = {name: v[i] for name, v in q.items()}
        for pair, dist, grads in model.linearise(qi, d_min + ACTIVATION):
            out.append(ClearanceRow(int(which[i]), float(dist), grads, pair))
    return out


#: Within a run of consecutive checked instants with a pair near its clearance, rows are
#: written at every ROW_STRIDE-th one and at the run's closest (the smoothness carries them
#: to the others; violations between are found by the final check at every sample).
ROW_STRIDE = 8


def _thin(near: np.ndarray, d: np.ndarray) -> np.ndarray:
    """Every ROW_STRIDE-th index of each run of consecutive indices in ``near``, its ends
    and its minimum of d."""
    if len(near) <= 2:
        return near
    runs = np.split(near, np.flatnonzero(np.diff(near) > 1) + 1)
    keep: set[int] = set()
    for r in runs:
        keep.update(r[::ROW_STRIDE].tolist())
        keep.add(int(r[-1]))
        keep.add(int(r[np.argmin(d[r])]))
    return np.array(sorted(keep), int)


def close_samples(arms: list[Arm], model: ClearanceModel, d_min: float) -> set[int]:
    """Samples between knots where a pair is under d_min: the closest sample of each run."""
    q = {a.name: a.samples()[0] for a in arms}
    d, _ = model.sample_distances(q)
    bad = np.flatnonzero(d < d_min - 1e-6)
    if not len(bad):
        return set()
    runs = np.split(bad, np.flatnonzero(np.diff(bad) > 1) + 1)
    return {int(r[np.argmin(d[r])]) for r in runs}


