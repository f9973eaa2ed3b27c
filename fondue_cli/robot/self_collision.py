"""Which pairs of one Panda's own capsules are checked, and why the others are not.

The eleven capsules of :mod:`.capsules` give 55 pairs per arm. Three kinds are left out:

* **adjacent** (10): a link and its neighbour through one joint (link0–link1 …
  link6–link7, link7–hand, hand–finger): their capsules overlap at the joint in every
  configuration (200,000 samples: 100 %) — the joint is where they meet, not a collision;
* **fixed together** (3 more): bodies on the same joint cannot move relative to each other
  (link7, the hand and both fingers all ride joint 7, the fingers locked open), so their
  distance never changes (link7–left finger 22.7 mm, link7–right finger 40.5 mm,
  finger–finger 65.6 mm);
* **never within 1 cm** (16, :data:`NEVER_CLOSE`), by sampling as MoveIt's setup assistant
  does ("never in collision"), with a margin: :func:`clearances` draws 200,000
  configurations uniformly in the joint limits (seed 0), takes each pair's smallest capsule
  distance, and refines the five closest samples by a bounded local minimisation
  (L-BFGS-B) of that pair's distance. A pair whose refined minimum stays at or above 1 cm
  is left out. No pair beyond the adjacent ones is in collision in every sample.

The numbers (``python -m fondue_cli.robot.self_collision``; min = refined smallest capsule
distance, then the share of samples in collision)::

    never within 1 cm (mm):  link3–fingers 15.0, link3–link5 17.2, link2–link4 38.7,
      link4–hand 43.0, link3–hand 50.2, link1–link4 66.9, link6–fingers 84.6,
      link1–link3 86.7, link0–link2 95.3, link4–link7 102.1, link4–link6 105.7,
      link0–link3 113.5, link3–link7 114.0, link3–link6 132.4
    checked, never in collision in the samples:  link0–link4 5.2 mm, link4–fingers 7.1 mm,
      link6–hand 9.1 mm
    checked, in collision in some samples:  link5–link7 33.1 %, link5–hand 14.7 %,
      link5–fingers 1.8–2.3 %, link0–link5/6/7/hand/fingers 0.6–2.1 %,
      link1–link5/6/7/hand/fingers 0.5–1.5 %, link2–link5/6/7/hand/fingers 0.3–0.8 %

26 pairs per arm are checked. link5–link7 and link5–hand are close by construction (link6
between them is short): at READY_Q their capsules are 7.0 mm and 35.4 mm apart (the URDF
meshes 22.1 mm and 66.8 mm). Over 20,000 uniform samples the capsules of link5 and link7
touch in 33 % of the configurations (joint 6 folding the wrist back) and the meshes in
6.3 %; in 65 % of the capsules' contacts the meshes are still 1 cm or more apart
(link5–hand: 14.9 %, 7.2 %, 33 %). A planner's margin for these pairs must be smaller than
for the world, and the capsules forbid part of joint 6's range that the real arm can use.
"""

from __future__ import annotations

import itertools

import numpy as np

from . import panda
from .batch_kinematics import Chain
from .capsules import CAPSULES, LINKS
from .distance import segment_segment

#: Links joined by one joint (their capsules overlap there).
ADJACENT: frozenset[frozenset[str]] = frozenset(
    frozenset(p) for p in [(f"panda_link{i}", f"panda_link{i + 1}") for i in range(7)]
    + [("panda_link7", "panda_hand"), ("panda_hand", "panda_leftfinger"),
       ("panda_hand", "panda_rightfinger")]
)

#: Pairs that never come within 1 cm of each other (see the module docstring), with the
#: smallest capsule distance found (m).
NEVER_CLOSE: dict[frozenset[str], float] = {
    frozenset(("panda_link3", "panda_rightfinger")): 0.0150,
    frozenset(("panda_link3", "panda_leftfinger")): 0.0150,
    frozenset(("panda_link3", "panda_link5")): 0.0172,
    frozenset(("panda_link2", "panda_link4")): 0.0387,
    frozenset(("panda_link4", "panda_hand")): 0.0430,
    frozenset(("panda_link3", "panda_hand")): 0.0502,
    frozenset(("panda_link1", "panda_link4")): 0.0669,
    frozenset(("panda_link6", "panda_leftfinger")): 0.0846,
    frozenset(("panda_link6", "panda_rightfinger")): 0.0846,
    frozenset(("panda_link1", "panda_link3")): 0.0867,
    frozenset(("panda_link0", "panda_link2")): 0.0953,
    frozenset(("panda_link4", "panda_link7")): 0.1021,
    frozenset(("panda_link4", "panda_link6")): 0.1057,
    frozenset(("panda_link0", "panda_link3")): 0.1135,
    frozenset(("panda_link3", "panda_link7")): 0.1140,
    frozenset(("panda_link3", "panda_link6")): 0.1324,
}

MARGIN = 0.01  # m: a pair whose sampled and refined minimum stays above this is never checked


def _arm_capsules(model) -> list[tuple[str, int, np.ndarray, np.ndarray, float]]:
    """(link, joint, a, b, r) of every capsule, endpoints in the frame of its joint."""
    out = []
    for name in LINKS:
        c = CAPSULES[name]
        frame = model.frames[model.getFrameId(name)]
        X = frame.placement
        a = X.rotation @ np.array(c.a) + X.translation
        b = X.rotation @ np.array(c.b) + X.translation
        out.append((name, frame.parentJoint, a, b, c.radius))
    return out


def _pair_distances(chain: Chain, caps, pairs, q: np.ndarray) -> np.ndarray:
    """Capsule distances (n, len(pairs)) of the given (i, j) capsule pairs at q (n, 7)."""
    R, p = chain.frames(q)
    n = q.shape[0]
    ends = []
    for _, joint, a, b, _r in caps:
        if joint == 0:
            ends.append((np.repeat(a[:, None], n, 1), np.repeat(b[:, None], n, 1)))
        else:
            Rj, pj = R[joint - 1], p[joint - 1]
            ends.append(tuple(pj + Rj[:, 0] * x[0] + Rj[:, 1] * x[1] + Rj[:, 2] * x[2] for x in (a, b)))
    out = np.empty((n, len(pairs)))
    for k, (i, j) in enumerate(pairs):
        d, _, _ = segment_segment(ends[i][0], ends[i][1], ends[j][0], ends[j][1])
        out[:, k] = d - caps[i][4] - caps[j][4]
    return out


def clearances(samples: int = 200_000, seed: int = 0, refine: int = 5
               ) -> dict[frozenset[str], tuple[float, float]]:
    """For every non-adjacent pair of one arm's capsules on different joints: the smallest
    distance (m) over ``samples`` uniform configurations, refined from the ``refine``
    closest samples by L-BFGS-B in the joint limits, and the fraction of samples in
    collision (capsule distance < 0)."""
    from scipy.optimize import minimize

    from .model import build_arm_model

    model = build_arm_model()
    chain = Chain(model)
    caps = _arm_capsules(model)
    pairs = [(i, j) for i, j in itertools.combinations(range(len(caps)), 2)
             if frozenset((caps[i][0], caps[j][0])) not in ADJACENT and caps[i][1] != caps[j][1]]
    rng = np.random.default_rng(seed)
    lo, hi = np.asarray(panda.Q_MIN), np.asarray(panda.Q_MAX)
    sampled = np.full(len(pairs), np.inf)
    best_q = np.zeros((len(pairs), 0, 7))
    best_k = np.zeros((len(pairs), 0))
    hits = np.zeros(len(pairs))
    chunk = 10_000
    for start in range(0, samples, chunk):
        q = rng.uniform(lo, hi, (min(chunk, samples - start), 7))
        d = _pair_distances(chain, caps, pairs, q)
        hits += (d < 0.0).sum(0)
        sampled = np.minimum(sampled, d.min(0))
        if refine:  # keep the `refine` closest samples of each pair
            idx = np.argsort(d, axis=0)[:refine].T  # (pairs, refine)
            cand_k = np.concatenate([best_k, np.take_along_axis(d.T, idx, 1)], axis=1)
            cand_q = np.concatenate([best_q, q[idx]], axis=1)
            keep = np.argsort(cand_k, axis=1)[:, :refine]
            best_k = np.take_along_axis(cand_k, keep, 1)
            best_q = np.take_along_axis(cand_q, keep[:, :, None], 1)
    out = {}
    bounds = list(zip(lo, hi))
    for k, (i, j) in enumerate(pairs):
        m = float(sampled[k])
        if refine and m < 0.1:  # pairs farther than 10 cm need no refinement to be excluded
            for q0 in best_q[k]:
                res = minimize(lambda x, pair=(i, j): _pair_distances(chain, caps, [pair], x[None])[0, 0],
                               q0, method="L-BFGS-B", bounds=bounds)
                m = min(m, float(res.fun))
        out[frozenset((caps[i][0], caps[j][0]))] = (m, float(hits[k] / samples))
    return out


def _report() -> None:
    rows = clearances()
    print(f"{'pair':<40} {'min (mm)':>9} {'in collision':>13}  decision")
    for pair, (m, frac) in sorted(rows.items(), key=lambda kv: kv[1][0]):
        a, b = sorted(pair, key=LINKS.index)
        decision = "never within 1 cm" if m >= MARGIN else "checked"
        print(f"{a + ' - ' + b:<40} {m * 1e3:>9.1f} {frac * 100:>12.2f}%  {decision}")


if __name__ == "__main__":
    _report()
