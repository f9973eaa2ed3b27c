"""Knots -> control samples, exactly (docs/task-format.md: "Between knots the control is held").

The dt-rate trajectory is the exact motion under each knot's held control, not a spline
fitted through the knots (thesis 3.1.1 used splines, which move off the dynamics): for
sample s in knot interval k at offset tau = (s mod D) dt,

    double integrator:  p = p_k + tau v_k + tau^2/2 u_k,  v = v_k + tau u_k,  a = u_k
    single integrator:  p = p_k + tau u_k,                v = u_k

so consecutive samples satisfy the integrator dynamics with step dt exactly, and the
samples at tau = 0 are the knots themselves (copied, not recomputed). After the last knot
the arm holds still: the last sample has a = 0 (and v = 0 for a single integrator).
"""

from __future__ import annotations

import numpy as np

from fondue_cli.planning.samples import Timeline


def upsample(tl: Timeline, x: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Knot states x (K, nx) and controls u (K-1, 3) -> position, velocity, acceleration (N, 3)."""
    s = np.arange(tl.N)
    k, tau = tl.locate(s)
    ku = np.minimum(k, tl.K - 2)
    t = tau[:, None]
    uk = u[ku]
    last = k == tl.K - 1
    if tl.order == 2:
        p = x[k, :3] + t * x[k, 3:] + 0.5 * t * t * uk
        v = x[k, 3:] + t * uk
        a = uk.copy()
        a[last] = 0.0
        at_knot = tau == 0.0
        p[at_knot] = x[k[at_knot], :3]
        v[at_knot] = x[k[at_knot], 3:]
    else:
        p = x[k, :3] + t * uk
        v = uk.copy()
        v[last] = 0.0
        a = np.zeros_like(p)
        at_knot = tau == 0.0
        p[at_knot] = x[k[at_knot], :3]
    return p, v, a


def knot_velocity(tl: Timeline, x: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Velocity at the knots (K, 3): the state (double) or the held control (single)."""
    if tl.order == 2:
        return x[:, 3:].copy()
    v = np.zeros((tl.K, 3))
    v[:-1] = u
    return v
