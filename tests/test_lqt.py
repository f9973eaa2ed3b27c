"""The four LQT solutions of the thesis (2.2.1-2.2.3) agree on the same problem."""

import numpy as np
import pytest

from fondue_cli.lqt.batch import batch_solve, transfer_matrices
from fondue_cli.lqt.condensed_qp import build_condensed
from fondue_cli.lqt.problem import Layout, LQTProblem, Rows
from fondue_cli.lqt.qp import solve
from fondue_cli.lqt.riccati import riccati_gains, rollout
from fondue_cli.lqt.sparse_qp import build_sparse
from fondue_cli.lqt.systems import integrator


def tracking_problem(order: int, K: int = 60, h: float = 0.02, seed: int = 0):
    """A reference with a via at 40 % and a goal, weighted by Q only where defined."""
    rng = np.random.default_rng(seed)
    sysm = integrator(order, h)
    nx = sysm.nx
    mu = np.zeros((K, nx))
    Q = np.zeros((K, nx, nx))
    x0 = rng.normal(size=nx) * 0.2
    mu[0] = x0
    Q[0] = np.eye(nx)
    kv = int(0.4 * (K - 1))
    mu[kv, :3] = rng.normal(size=3) * 0.3
    Q[kv, :3, :3] = 1e3 * np.eye(3)
    mu[-1, :3] = rng.normal(size=3) * 0.3
    Q[-1] = 1e3 * np.eye(nx)
    R = np.tile(1e-3 * np.eye(3), (K - 1, 1, 1))
    return sysm, x0, mu, Q, R


@pytest.mark.parametrize("order", [1, 2])
def test_batch_dp_and_qp_agree(order):
    sysm, x0, mu, Q, R = tracking_problem(order)
    K = mu.shape[0]
    u_b, x_b = batch_solve(sysm.A, sysm.B, x0, mu, Q, R)
    gains = riccati_gains(sysm.A, sysm.B, mu, Q, R)
    u_dp, x_dp = rollout(sysm.A, sysm.B, gains, x0)
    np.testing.assert_allclose(u_dp, u_b, atol=1e-8, rtol=0)
    np.testing.assert_allclose(x_dp, x_b, atol=1e-8, rtol=0)

    layout = Layout(1, K, sysm.nx, sysm.nu)
    problem = LQTProblem(sysm, layout, 1e-3, Rows.empty(layout.n), Rows.empty(layout.n),
                         x0=x0[None], mu=mu[None], Q=Q[None])
    for form in (build_sparse(problem), build_condensed(problem)):
        res = solve(form.qp)
        assert res.status == "solved"
        x, u = layout.split(form.z(res.z))
        np.testing.assert_allclose(u[0], u_b, atol=1e-8, rtol=0)
        np.testing.assert_allclose(x[0], x_b, atol=1e-8, rtol=0)


def test_transfer_matrices_reproduce_the_dynamics():
    sysm = integrator(2, 0.05)
    K = 7
    Sx, Su = transfer_matrices(sysm.A, sysm.B, K)
    rng = np.random.default_rng(1)
    x0, u = rng.normal(size=6), rng.normal(size=(K - 1, 3))
    x = [x0]
    for k in range(K - 1):
        x.append(sysm.A @ x[-1] + sysm.B @ u[k])
    np.testing.assert_allclose((Sx @ x0 + Su @ u.reshape(-1)).reshape(K, 6), np.array(x), atol=1e-14)


def test_dp_feedback_corrects_a_disturbed_state():
    """DP gains pull a pushed state back towards the reference (thesis 4.1.3)."""
    sysm, x0, mu, Q, R = tracking_problem(2)
    gains = riccati_gains(sysm.A, sysm.B, mu, Q, R)
    _, x_nom = rollout(sysm.A, sysm.B, gains, x0)
    x = x0 + np.r_[0.05, 0, 0, 0, 0, 0]
    for t in range(len(mu) - 1):
        x = sysm.A @ x + sysm.B @ gains.control(t, x)
    assert np.linalg.norm(x[:3] - x_nom[-1, :3]) < 1e-3
