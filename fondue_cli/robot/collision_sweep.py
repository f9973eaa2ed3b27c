"""The collision model's check of a whole trajectory at once: every checked pair at every sample.

**A trajectory** (:meth:`~fondue_cli.robot.collision.CollisionModel.sweep`, by a
:class:`Sweeper`): batched forward kinematics
(:mod:`.batch_kinematics`) and numpy distances over every sample at once, exact where it
matters. Per shape pair and window of consecutive samples, a lower bound first, from
bounding spheres swept over the window (for a fixed box or cylinder, from the distance to
its box); only in windows where it is below ``threshold`` every sample exactly: closed form
for capsule–capsule and capsule–box, a golden-section search for capsule–cylinder
(:mod:`.distance`), coal for the rest (box–box, cylinder–cylinder, box–cylinder, and a
capsule inside a cylinder) after a tighter bound from bounding capsules and boxes. A
distance below the threshold is therefore always exact (it equals
:meth:`~fondue_cli.robot.collision.CollisionModel.distances` to 1e-10 m); one at or above
it may be a lower bound. On benchmarks/collision.py's 5 s two-arm plan (5,001 samples, 250
pairs) the sweep exact below 5 cm takes 0.06–0.09 s (two runs on 2 shared cores),
3,400–5,300 times less than the URDF meshes would.
"""

from __future__ import annotations

import math

import coal
import numpy as np

from .batch_kinematics import Chain
from .collision_results import Pair, Sweep
from .collision_shapes import BOX, CAPSULE, BodyPiece
from .distance import point_box, segment_box, segment_cylinder, segment_segment

_CC, _CB_STATIC, _CB_MOVING, _OTHER = 0, 1, 2, 3  # narrow phases of the sweep


class Sweeper:
    """The batched check of a collision model's shape pairs over trajectories.

    Args:
        pieces: every shape of the model, by index; ``anchor`` 0 is the world, ``1 + 7 k + j``
            joint j + 1 of arm k.
        shape_pairs: the checked shape pairs (u, v), grouped by body pair in ``pairs`` order:
            the group of pair k starts at ``starts[k]``.
        starts: per body pair the index of its first shape pair.
        multi: the body pairs of several shape pairs.
        chains: per arm its batched forward kinematics.
        pairs: the checked body pairs.
        request: the coal distance request of the pairs coal computes.

    At construction, the index tables: per shape, its anchor, proxy capsule, bounding
    sphere and box frame; per shape pair, its narrow phase.
    """

    def __init__(self, pieces: list[BodyPiece], shape_pairs: list[tuple[int, int]], starts: np.ndarray,
                 multi: np.ndarray, chains: list[Chain], pairs: tuple[Pair, ...],
                 request: coal.DistanceRequest) -> None:
        self._pieces = pieces
        self._shape_pairs = shape_pairs
        self._starts = starts
        self._multi = multi
        self._chains = chains
        self.pairs = pairs
        self._request = request
        self._anchors = 1 + 7 * len(chains)
        P = self._pieces
        self._anchor = np.array([p.anchor for p in P], int)
        self._moving = np.nonzero(self._anchor != 0)[0]
        self._static = np.nonzero(self._anchor == 0)[0]
        prox = [p.proxy() for p in P]
        self._A = np.array([x[0] for x in prox]).reshape(-1, 3)
        self._B = np.array([x[1] for x in prox]).reshape(-1, 3)
        self._r = np.array([x[2] for x in prox], float)
        self._C = np.array([p.p for p in P]).reshape(-1, 3)
        self._R = np.array([p.R for p in P]).reshape(-1, 3, 3)
        self._rho = np.array([p.bounding_radius() for p in P], float)
        self._kind = np.array([p.kind for p in P], int)
        self._half = np.array([p.half for p in P]).reshape(-1, 3)
        boxy = [n for n, p in enumerate(P) if p.kind != CAPSULE and p.anchor != 0]
        self._moving_box = np.full(len(P), -1, int)  # shape -> index among moving boxes/cylinders
        self._moving_box[boxy] = np.arange(len(boxy))
        self._moving_boxes = np.array(boxy, int)
        u = np.array([p[0] for p in self._shape_pairs], int)
        v = np.array([p[1] for p in self._shape_pairs], int)
        ku, kv = self._kind[u], self._kind[v]
        cls = np.full(len(u), _OTHER, int)
        cls[(ku == CAPSULE) & (kv == CAPSULE)] = _CC
        # a capsule against a box or a cylinder: u is then the capsule, v the other
        cb = (ku == CAPSULE) != (kv == CAPSULE)
        cap = np.where(ku == CAPSULE, u, v)
        other = np.where(ku == CAPSULE, v, u)
        cls[cb & (self._anchor[other] == 0)] = _CB_STATIC
        cls[cb & (self._anchor[other] != 0)] = _CB_MOVING
        self._pu = np.where(cb, cap, u)
        self._pv = np.where(cb, other, v)
        self._class = cls

    def _anchor_frames(self, qs: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
        """World frames of every anchor: R (anchors, 3, 3, n), p (anchors, 3, n)."""
        n = qs[0].shape[0]
        R = np.empty((self._anchors, 3, 3, n))
        p = np.empty((self._anchors, 3, n))
        R[0] = np.eye(3)[:, :, None]
        p[0] = 0.0
        for k, chain in enumerate(self._chains):
            Rk, pk = chain.frames(qs[k])
            R[1 + 7 * k:8 + 7 * k] = Rk
            p[1 + 7 * k:8 + 7 * k] = pk
        return R, p

    def sweep(self, full: list[np.ndarray], N: int, threshold: float, window: int) -> Sweep:
        """Signed distances of every checked pair at the N samples of ``full`` (per arm its
        (N, 7) joint positions): see :meth:`fondue_cli.robot.collision.CollisionModel.sweep`."""
        S = len(self._shape_pairs)
        counts = {"capsule-capsule": 0, "capsule-box": 0, "capsule-cylinder": 0, "coal": 0}
        if not S:
            return Sweep(self.pairs, float(threshold), np.zeros((N, 0)), np.full(N, np.inf),
                         np.zeros(N, int), math.inf, 0, Pair("", ""), counts, 0)
        frames = self._anchor_frames(full)
        world = self._world(frames, N)
        K = int(window)
        W = -(-N // K)
        samples = np.minimum(np.arange(W)[:, None] * K + np.arange(K), N - 1)  # (W, K)
        out = np.repeat(self._window_bounds(world, samples), K, axis=1)[:, :N]
        sw, ww = np.nonzero(out[:, ::K] < threshold)
        if len(sw):
            ss = np.repeat(sw, K)
            tt = samples[ww].ravel()
            keep = np.ones(len(tt), bool)
            keep[1:] = (tt[1:] != tt[:-1]) | (ss[1:] != ss[:-1])  # the last window's repeats
            self._exact(frames, world, ss[keep], tt[keep], threshold, out, counts)
        d = out[self._starts]
        for k in self._multi:
            lo, hi = self._starts[k], self._starts[k + 1] if k + 1 < len(self._starts) else S
            d[k] = out[lo:hi].min(0)
        d = np.ascontiguousarray(d.T)  # (N, P)
        closest = d.argmin(1)
        mins = d[np.arange(N), closest]
        i = int(np.argmin(mins))
        return Sweep(self.pairs, float(threshold), d, mins, closest, float(mins[i]), i,
                     self.pairs[int(closest[i])], counts, N * S)

    def _world(self, frames: tuple[np.ndarray, np.ndarray], N: int) -> dict[str, np.ndarray]:
        """Every shape's proxy capsule ends A, B and centre C in the world, (3, shapes, N),
        and the world axes RB (3, 3, moving boxes, N) of the boxes and cylinders that move."""
        AR, Ap = frames
        out = {}
        mv, st = self._moving, self._static
        for key, local in (("A", self._A), ("B", self._B), ("C", self._C)):
            w = np.empty((3, len(self._pieces), N))
            w[:, st] = local[st].T[:, :, None]
            for n in mv:
                a, x = self._anchor[n], local[n]
                R = AR[a]
                w[:, n] = Ap[a] + R[:, 0] * x[0] + R[:, 1] * x[1] + R[:, 2] * x[2]
            out[key] = w
        mb = self._moving_boxes
        out["RB"] = np.einsum("bijn,bjk->ikbn", AR[self._anchor[mb]], self._R[mb])
        return out

    def _window_bounds(self, world: dict[str, np.ndarray], samples: np.ndarray) -> np.ndarray:
        """Lower bounds (shape pairs, windows) over windows of samples (W, K) (see sweep)."""
        C = world["C"]
        mid = samples[:, samples.shape[1] // 2]
        Cm = C[:, :, mid]  # (3, shapes, W)
        dev = np.sqrt(((C[:, :, samples] - Cm[:, :, :, None]) ** 2).sum(0)).max(-1)  # (shapes, W)
        radius = self._rho[:, None] + dev
        u, v, cls = self._pu, self._pv, self._class
        D = Cm[:, u] - Cm[:, v]
        lb = np.sqrt(D[0] * D[0] + D[1] * D[1] + D[2] * D[2]) - radius[u] - radius[v]
        fixed = np.nonzero(cls == _CB_STATIC)[0]  # the box around a fixed box or cylinder
        if len(fixed):
            U, V = u[fixed], v[fixed]
            rel = Cm[:, U] - self._C[V].T[:, :, None]  # (3, pairs, W)
            R = self._R[V]  # (pairs, 3, 3)
            x = np.stack([R[:, 0, i, None] * rel[0] + R[:, 1, i, None] * rel[1]
                          + R[:, 2, i, None] * rel[2] for i in range(3)])
            lb[fixed] = point_box(x, self._half[V].T[:, :, None]) - radius[U]
        return lb

    def _exact(self, frames, world, ss: np.ndarray, tt: np.ndarray, threshold: float,
               out: np.ndarray, counts: dict[str, int], block: int = 200_000) -> None:
        """Exact distances of the items (shape pair ss, sample tt) into ``out``."""
        A, B, C = world["A"], world["B"], world["C"]
        cls = self._class[ss]
        for c in (_CC, _CB_STATIC, _CB_MOVING, _OTHER):
            sel = np.nonzero(cls == c)[0]
            for b0 in range(0, len(sel), block):
                m = sel[b0:b0 + block]
                s, t = ss[m], tt[m]
                U, V = self._pu[s], self._pv[s]
                if c == _CC:
                    dist, _, _ = segment_segment(A[:, U, t], B[:, U, t], A[:, V, t], B[:, V, t])
                    out[s, t] = dist - self._r[U] - self._r[V]
                    counts["capsule-capsule"] += len(m)
                elif c == _OTHER:
                    self._exact_other(frames, world, s, t, threshold, out, counts)
                else:  # the capsule's segment in the frame of the box or cylinder
                    if c == _CB_STATIC:
                        R, centre = self._R[V], self._C[V].T  # (m, 3, 3), (3, m)
                    else:
                        R = world["RB"][:, :, self._moving_box[V], t].transpose(2, 0, 1)
                        centre = C[:, V, t]
                    P, Q = (np.einsum("mji,jm->im", R, E[:, U, t] - centre) for E in (A, B))
                    box = self._kind[V] == BOX
                    if np.any(box):
                        k = np.nonzero(box)[0]
                        out[s[k], t[k]] = segment_box(P[:, k], Q[:, k], self._half[V[k]].T) - self._r[U[k]]
                        counts["capsule-box"] += len(k)
                    if not np.all(box):
                        k = np.nonzero(~box)[0]
                        h = self._half[V[k]]
                        sd = segment_cylinder(P[:, k], Q[:, k], h[:, 0], h[:, 2])
                        out[s[k], t[k]] = sd - self._r[U[k]]
                        counts["capsule-cylinder"] += len(k)
                        inside = np.nonzero(sd <= 1e-12)[0]  # overlapping: coal's penetration depth
                        if len(inside):
                            k = k[inside]
                            out[s[k], t[k]] = self._coal(frames, U[k], V[k], t[k])
                            counts["coal"] += len(k)

    def _exact_other(self, frames, world, s: np.ndarray, t: np.ndarray, threshold: float,
                     out: np.ndarray, counts: dict[str, int]) -> None:
        """Two boxes, two cylinders, a box and a cylinder: a lower bound from their bounding
        capsules and the boxes around them; coal where it is below the threshold."""
        A, B, C = world["A"], world["B"], world["C"]
        AR, _ = frames
        U, V = self._pu[s], self._pv[s]
        dist, _, _ = segment_segment(A[:, U, t], B[:, U, t], A[:, V, t], B[:, V, t])
        bound = dist - self._r[U] - self._r[V]
        for X, Y in ((U, V), (V, U)):  # the capsule around X against the box around Y
            Ra = AR[self._anchor[Y], :, :, t]  # (m, 3, 3)
            R = np.einsum("mij,mjk->mik", Ra, self._R[Y])
            c = C[:, Y, t]
            ends = [np.einsum("mji,jm->im", R, E[:, X, t] - c) for E in (A, B)]
            bound = np.maximum(bound, segment_box(ends[0], ends[1], self._half[Y].T) - self._r[X])
        out[s, t] = np.maximum(out[s, t], bound)
        near = np.nonzero(bound < threshold)[0]
        if len(near):
            out[s[near], t[near]] = self._coal(frames, U[near], V[near], t[near])
            counts["coal"] += len(near)

    def _coal(self, frames, U: np.ndarray, V: np.ndarray, t: np.ndarray) -> np.ndarray:
        """coal's signed distance between shapes U and V (arrays) at samples t."""
        AR, Ap = frames
        P = self._pieces
        poses = []
        for Z in (U, V):  # the shapes' world placements
            Ra, pa = AR[self._anchor[Z], :, :, t], Ap[self._anchor[Z], :, t]  # (m, 3, 3), (m, 3)
            poses.append((np.einsum("mij,mjk->mik", Ra, self._R[Z]),
                          pa + np.einsum("mij,mj->mi", Ra, self._C[Z])))
        (Ru, pu), (Rv, pv) = poses
        req, res = self._request, coal.DistanceResult()
        Ta, Tb = coal.Transform3s(), coal.Transform3s()
        values = np.empty(len(t))
        for m in range(len(t)):
            Ta.setTransform(Ru[m], pu[m])
            Tb.setTransform(Rv[m], pv[m])
            res.clear()  # coal keeps a penetration of an earlier call in a reused result
            values[m] = coal.distance(P[U[m]].geometry, Ta, P[V[m]].geometry, Tb, req, res)
        return values
