"""The compiled terms of the sequence estimator (``geometry.window_kernel``) against
finite differences of their own costs, on a window the estimator solved on a
generated sequence (2 % outliers, so some points sit in the Cauchy kernel's tail):
the gradients are the exact gradients, the Hessians the IRLS Gauss-Newton ones."""

import numpy as np
import pytest

from vibrack.geometry.motion_prior import MotionPrior
from vibrack.geometry.sequences import SequenceSpec
from vibrack.geometry.theta_profile import profile_cost
from vibrack.geometry.window_prior import LocalProblem
from vibrack.geometry.window_terms import N_LOCAL, N_SHARED, normal_equations

from .fed import fed_estimator


@pytest.fixture(scope="module")
def solved():
    est = fed_estimator(73_200, 24, SequenceSpec(noise_px=2.0, outlier_rate=0.02))
    st = est.state
    x = np.stack([fr.x for fr in st.frames]) + 0.01  # off the optimum: a gradient to see
    return est, st, est._data(st), x


def _z(s, x):
    return np.concatenate([s, x.reshape(-1)])


def test_the_window_gradient_is_the_costs_and_H_is_gauss_newtons(solved):
    est, st, data, x = solved
    k, sigma = est.config.outlier_scale, est.noise_px
    ne = normal_equations(data, st.R_b0, st.s, x, sigma, k)
    n = len(x)

    def split(z):
        return z[:N_SHARED], z[N_SHARED:].reshape(n, N_LOCAL)

    z0, h = _z(st.s, x), 1e-6
    grad = np.zeros_like(z0)
    J = np.zeros((n * 20, len(z0)))  # whitened residual components by parameter
    sw = np.sqrt(data.conf) / sigma
    for p in range(len(z0)):
        zp, zm = z0.copy(), z0.copy()
        zp[p] += h
        zm[p] -= h
        plus = normal_equations(data, st.R_b0, *split(zp), sigma, k)
        minus = normal_equations(data, st.R_b0, *split(zm), sigma, k)
        grad[p] = (plus.cost - minus.cost) / (2 * h)
        rp, rm = plus.residual_vec_px, minus.residual_vec_px
        J[:, p] = ((rp - rm) * sw[..., None]).reshape(-1) / (2 * h)
    g = np.concatenate([ne.g_s, ne.g_l.reshape(-1)])
    assert g == pytest.approx(grad, rel=1e-4, abs=1e-3 * np.abs(grad).max())
    w = np.repeat((ne.weights * data.weights()[:, None]).reshape(-1), 2)
    H_fd = J.T @ (J * w[:, None])
    H = np.zeros_like(H_fd)
    H[:N_SHARED, :N_SHARED] = ne.H_ss
    for i in range(n):
        a = slice(N_SHARED + N_LOCAL * i, N_SHARED + N_LOCAL * (i + 1))
        H[:N_SHARED, a], H[a, :N_SHARED], H[a, a] = ne.H_sl[i], ne.H_sl[i].T, ne.H_ll[i]
    assert pytest.approx(H_fd, rel=1e-4, abs=1e-5 * np.abs(H_fd).max()) == H
    assert ne.weights.min() < 0.5 < ne.weights.max()  # some points in the kernel's tail


def test_a_frames_local_term_has_the_costs_gradient(solved):
    est, st, data, x = solved
    local = LocalProblem(st, type(data)(data.xy[-1:], data.conf[-1:], data.mount, data.cuboid),
                         est.noise_px, est.config)  # fmt: skip
    motion = MotionPrior.of(0.5, est.config)
    prev = x[-2]
    cost, H, g = local._total(x[-1], prev, motion)
    h = 1e-6
    for p in range(N_LOCAL):
        dx = np.eye(N_LOCAL)[p] * h
        fd = (local._total(x[-1] + dx, prev, motion)[0]
              - local._total(x[-1] - dx, prev, motion)[0]) / (2 * h)  # fmt: skip
        assert g[p] == pytest.approx(fd, rel=1e-4, abs=1e-6)
    assert np.allclose(H, H.T) and np.all(np.linalg.eigvalsh(H) > 0)
    # the same data term as the window's, for the frame alone
    one = type(data)(data.xy[-1:], data.conf[-1:], data.mount, data.cuboid)
    window_cost = normal_equations(
        one, st.R_b0, st.s, x[-1:], est.noise_px, est.config.outlier_scale
    ).cost
    assert local._total(x[-1], None, None)[0] == pytest.approx(window_cost)


def test_the_profile_is_the_local_cost_minimised_over_the_offsets(solved):
    """At each theta the profile's three Gauss-Newton steps on (a, b) reach the minimum
    of the frame's data and motion cost over (a, b) (found here by brute force)."""
    est, st, data, x = solved
    local = LocalProblem(st, type(data)(data.xy[-1:], data.conf[-1:], data.mount, data.cuboid),
                         est.noise_px, est.config)  # fmt: skip
    motion = MotionPrior.of(0.5, est.config)
    best, _ = local.solve(x[-1], x[-2], 0.5)
    thetas = best[0] + np.deg2rad([-2.0, 0.0, 2.0])
    F = profile_cost(local, thetas, best, x[-2], motion)
    for th, f in zip(thetas, F, strict=True):
        grid = [
            local._total(np.array([th, best[1] + da, best[2] + db]), x[-2], motion)[0]
            for da in np.linspace(-0.02, 0.02, 41)
            for db in np.linspace(-0.02, 0.02, 41)
        ]
        assert f <= min(grid) + 1e-3 * abs(min(grid))


def test_the_windows_posterior_gradient_is_its_costs_with_every_term(solved):
    """``window_posterior`` (one compiled evaluation of the reprojection, motion and
    prior terms and a pinned theta, as ``solve_window`` runs it): its gradient is the
    finite difference of its own cost, and its cost is the terms' sum."""
    from vibrack.geometry.window_kernel import window_posterior
    from vibrack.geometry.window_prior import window_motion
    from vibrack.geometry.window_terms import BEHIND_COST, MIN_DEPTH_M, mount_rotation

    est, st, data, x = solved
    n = len(x)
    motion = window_motion(st.frames, est.config)
    steps = [np.ascontiguousarray(np.broadcast_to(a, (n - 1, 3)), dtype=float)
             for a in (motion.hold, motion.move, motion.centre)]  # fmt: skip
    sigma = np.broadcast_to(est.noise_px, (10,)).astype(float)
    k2 = float(est.config.outlier_scale**2)
    pin = N_SHARED + N_LOCAL * (n - 1)

    def evaluate(z):
        s, xx = z[:N_SHARED], np.ascontiguousarray(z[N_SHARED:].reshape(n, N_LOCAL))
        return window_posterior(
            data.xy, data.conf, data.mount, data.cuboid, data.weights(),
            mount_rotation(st.R_b0, s), s, xx, sigma, k2, BEHIND_COST, MIN_DEPTH_M, *steps,
            float(motion.move_share), st.prior.L, st.prior.g, st.prior.z0, pin, 0.3, 50.0,
        )  # fmt: skip

    z0 = _z(st.s, x)
    cost, H, g, _, _ = evaluate(z0)
    h = 1e-6
    fd = np.array([(evaluate(z0 + h * e)[0] - evaluate(z0 - h * e)[0]) / (2 * h)
                   for e in np.eye(len(z0))])  # fmt: skip
    assert g == pytest.approx(fd, rel=1e-4, abs=1e-3 * np.abs(fd).max())
    data_term = normal_equations(data, st.R_b0, st.s, x, est.noise_px, est.config.outlier_scale)
    motion_term = np.sum(motion.terms(np.diff(x, axis=0))[0])
    pinned = 0.5 * 50.0 * (x[-1, 0] - 0.3) ** 2
    want = data_term.cost + motion_term + st.prior.cost(z0[: N_SHARED + N_LOCAL]) + pinned
    assert cost == pytest.approx(want, rel=1e-12)
    assert np.allclose(H, H.T)
