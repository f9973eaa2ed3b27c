"""Discrete-time integrator systems x_{k+1} = A x_k + B u_k (thesis 2.2, 2.2.5, 3.1.1).

Every axis of the end-effector is an independent chain of integrators; ``dim`` axes are
stacked so that the state of one arm at one knot is

* single integrator (``order=1``): x = p (dim),            u = v  (velocity),
* double integrator (``order=2``): x = [p; v] (2 dim),      u = a  (acceleration),

with the exact zero-order-hold matrices for the step h (= knot_dt), thesis eq. in 2.2.5::

    single:  A = I,                 B = h I
    double:  A = [[I, h I], [0, I]], B = [[h^2/2 I], [h I]]

(The thesis's 3.1.1 prints B = [(dt D)^2; 2/(dt D)], a typo for [(dt D)^2/2; dt D].)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Integrator:
    """An integrator chain of ``order`` 1 or 2 on ``dim`` axes with time step ``h`` (s)."""

    order: int
    h: float
    dim: int
    A: np.ndarray  # (nx, nx)
    B: np.ndarray  # (nx, nu)

    @property
    def nx(self) -> int:
        """State size: dim (positions) or 2 dim (positions then velocities)."""
        return self.order * self.dim

    @property
    def nu(self) -> int:
        """Control size: dim (velocities or accelerations)."""
        return self.dim


def integrator(order: int, h: float, dim: int = 3) -> Integrator:
    """The exact ZOH integrator of ``order`` (1 or 2) for step ``h`` on ``dim`` axes."""
    if order not in (1, 2):
        raise ValueError(f"integrator order must be 1 or 2, not {order}")
    if not h > 0:
        raise ValueError(f"time step must be positive, not {h}")
    eye = np.eye(dim)
    if order == 1:
        A = eye.copy()
        B = h * eye
    else:
        A = np.block([[eye, h * eye], [np.zeros((dim, dim)), eye]])
        B = np.vstack([0.5 * h * h * eye, h * eye])
    return Integrator(order=order, h=float(h), dim=dim, A=A, B=B)

