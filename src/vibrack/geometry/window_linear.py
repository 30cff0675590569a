"""The window's linear algebra by its structure: solves and theta's variances in O(N).

The window's information H (P, P), P = 7 + 3N, ordered (s, x_0, ..., x_(N-1)) as in
``window_terms``, is an arrow: the camera's 7 rows and columns are dense, and the
frames' 3N form a block-tridiagonal B, because only the motion prior links frames and
only neighbours (the prior of term (3) sits on (s, x_0), the damping and a pinned
theta on the diagonal).  Eliminating the frames first, by the block Thomas algorithm
on B, leaves the 7 x 7 Schur complement of the camera (Triggs et al., "Bundle
adjustment: a modern synthesis", 2000, sec. 6.1): O(N) in the window's length where a
dense solve is O(N^3), so a long window costs little more than a short one.

Every entry outside that structure is taken to be zero (``tests/geometry/
test_window_linear.py`` checks a real window's H); B's pivots are not exchanged, as
in the block LU of a positive-definite or diagonally dominant matrix, and a singular
pivot or camera complement raises ``LinAlgError`` as ``np.linalg.solve`` does.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from vibrack.geometry.window_terms import N_LOCAL as _NL
from vibrack.geometry.window_terms import N_SHARED as _NS


@njit(cache=True)
def _mm(A, B):
    """A (p, q) @ B (q, r) by loops: BLAS's call costs more than these sizes' flops."""
    p, q, r = A.shape[0], A.shape[1], B.shape[1]
    out = np.zeros((p, r))
    for i in range(p):
        for k in range(q):
            a = A[i, k]
            if a != 0.0:
                for j in range(r):
                    out[i, j] += a * B[k, j]
    return out


@njit(cache=True)
def _inv3(M):
    """(inverse (3, 3), True) of M (3, 3) by its adjugate, or (zeros, False) where M
    is singular to working precision."""
    a, b, c = M[0, 0], M[0, 1], M[0, 2]
    d, e, f = M[1, 0], M[1, 1], M[1, 2]
    g, h, i = M[2, 0], M[2, 1], M[2, 2]
    A, B, C = e * i - f * h, f * g - d * i, d * h - e * g
    det = a * A + b * B + c * C
    out = np.zeros((3, 3))
    scale = max(abs(a), abs(e), abs(i), 1e-300)
    if not abs(det) > 1e-14 * scale**3:
        return out, False
    out[0, 0], out[1, 0], out[2, 0] = A / det, B / det, C / det
    out[0, 1], out[1, 1], out[2, 1] = (
        (c * h - b * i) / det,
        (a * i - c * g) / det,
        (b * g - a * h) / det,
    )
    out[0, 2], out[1, 2], out[2, 2] = (
        (b * f - c * e) / det,
        (c * d - a * f) / det,
        (a * e - b * d) / det,
    )
    return out, True


@njit(cache=True)
def _frames_eliminated(H, R):
    """B^-1 [R_l | C] (3N, m + 7) for H's frame block B and its camera border C
    (3N, 7), R (P, m); the forward pivots (N, 3, 3); and success.  Written as loops
    over the 3 x 3 blocks into buffers made once (a pivot's inverse aside): at these
    sizes array calls, not flops, would set the time."""
    N = (H.shape[0] - _NS) // _NL
    m = R.shape[1]
    w = m + _NS
    Q = np.empty((N * _NL, w))
    for i in range(N):
        o = _NS + _NL * i
        for a in range(_NL):
            for j in range(m):
                Q[_NL * i + a, j] = R[o + a, j]
            for j in range(_NS):
                Q[_NL * i + a, m + j] = H[o + a, j]
    pivots = np.empty((N, _NL, _NL))
    pivots_inv = np.empty((N, _NL, _NL))
    G = np.empty((_NL, _NL))
    D = np.empty((_NL, _NL))
    for i in range(N):
        o, r = _NS + _NL * i, _NL * i
        for a in range(_NL):
            for b in range(_NL):
                D[a, b] = H[o + a, o + b]
        if i > 0:  # eliminate frame i - 1: G = E P^-1, D -= G F, Q_i -= G Q_(i-1)
            for a in range(_NL):
                for b in range(_NL):
                    acc = 0.0
                    for k in range(_NL):
                        acc += H[o + a, o - _NL + k] * pivots_inv[i - 1, k, b]
                    G[a, b] = acc
            for a in range(_NL):
                for b in range(_NL):
                    acc = 0.0
                    for k in range(_NL):
                        acc += G[a, k] * H[o - _NL + k, o + b]
                    D[a, b] -= acc
                for j in range(w):
                    acc = 0.0
                    for k in range(_NL):
                        acc += G[a, k] * Q[r - _NL + k, j]
                    Q[r + a, j] -= acc
        inv, ok = _inv3(D)
        if not ok:
            return Q, pivots, False
        pivots[i], pivots_inv[i] = D, inv
    tmp = np.empty((_NL, w))
    for i in range(N - 1, -1, -1):
        o, r = _NS + _NL * i, _NL * i
        for a in range(_NL):
            for j in range(w):
                acc = Q[r + a, j]
                if i < N - 1:
                    for k in range(_NL):
                        acc -= H[o + a, o + _NL + k] * Q[r + _NL + k, j]
                tmp[a, j] = acc
        for a in range(_NL):
            for j in range(w):
                acc = 0.0
                for k in range(_NL):
                    acc += pivots_inv[i, a, k] * tmp[k, j]
                Q[r + a, j] = acc
    return Q, pivots, True


@njit(cache=True)
def _arrow_solve(H, R):
    """(X (P, m) with H X = R, success)."""
    m = R.shape[1]
    Z, _, ok = _frames_eliminated(H, R)
    X = np.zeros(R.shape)
    if not ok:
        return X, False
    U, Y = Z[:, :m], Z[:, m:]
    border = H[:_NS, _NS:]
    S = H[:_NS, :_NS] - _mm(border, Y)
    if not np.all(np.isfinite(S)):
        return X, False
    Xs = np.linalg.solve(S, R[:_NS] - _mm(border, U))
    X[:_NS] = Xs
    X[_NS:] = U - _mm(Y, Xs)
    return X, True


@njit(cache=True)
def _theta_variances(H):
    """(diag(H^-1) at each frame's theta (N,), success) for a symmetric H: B^-1's
    diagonal blocks from the forward and backward pivots (block i's Schur complement
    in a chain is its own block less what each side contributes), plus the camera's
    share Y S^-1 Y' (Y = B^-1 C)."""
    N = (H.shape[0] - _NS) // _NL
    Z, forward, ok = _frames_eliminated(H, np.zeros((H.shape[0], 0)))
    var = np.full(N, np.inf)
    if not ok:
        return var, False
    S = H[:_NS, :_NS] - _mm(H[:_NS, _NS:], Z)
    if not np.all(np.isfinite(S)):
        return var, False
    S_inv = np.linalg.inv(S)
    backward = np.empty((_NL, _NL))
    for i in range(N - 1, -1, -1):
        o = _NS + _NL * i
        D = H[o : o + _NL, o : o + _NL]
        if i == N - 1:
            backward = D.copy()
        else:
            b_inv, ok = _inv3(backward)
            if not ok:
                return var, False
            upper = H[o : o + _NL, o + _NL : o + 2 * _NL]
            backward = D - _mm(_mm(upper, b_inv), H[o + _NL : o + 2 * _NL, o : o + _NL])
        block_inv, ok = _inv3(forward[i] + backward - D)
        if not ok:
            return var, False
        camera = 0.0  # y S^-1 y' of the frame's theta row y of B^-1 C
        for a in range(_NS):
            for b in range(_NS):
                camera += Z[_NL * i, a] * S_inv[a, b] * Z[_NL * i, b]
        var[i] = block_inv[0, 0] + camera
    return var, True


@njit(cache=True)
def first_frame_marginalised(H, b, z_here, drift_var):
    """The prior on (s, x_1) (L (10, 10), mean (10,)) from the joint quadratic
    1/2 dz' H dz + b' dz of (s, x_0, x_1) (H (13, 13), b (13,)) at z = (s, x_0, x_1):
    the Schur complement of x_0, its mean z_here - L^-1 g at z_here = (s, x_1), and
    the camera's random walk (variances drift_var (7,)) added to the covariance of s
    (``window_prior.WindowPrior.marginalise_first``)."""
    keep = np.empty(_NS + _NL, np.int64)
    for k in range(_NS):
        keep[k] = k
    for k in range(_NL):
        keep[_NS + k] = _NS + _NL + k
    nk = _NS + _NL
    Hmm = H[_NS : _NS + _NL, _NS : _NS + _NL].copy()
    for k in range(_NL):
        Hmm[k, k] += 1e-12
    Hmm_inv = np.linalg.inv(Hmm)
    hr = np.empty((nk, _NL))  # H_km H_mm^-1
    for r in range(nk):
        for c in range(_NL):
            acc = 0.0
            for k in range(_NL):
                acc += H[keep[r], _NS + k] * Hmm_inv[k, c]
            hr[r, c] = acc
    L = np.empty((nk, nk))
    g = np.empty(nk)
    for r in range(nk):
        acc = b[keep[r]]
        for k in range(_NL):
            acc -= hr[r, k] * b[_NS + k]
        g[r] = acc
        for c in range(nk):
            acc = H[keep[r], keep[c]]
            for k in range(_NL):
                acc -= hr[r, k] * H[keep[c], _NS + k]
            L[r, c] = acc
    for k in range(nk):
        L[k, k] += 1e-12
    cov = np.linalg.inv(L)
    mean = z_here.copy()
    for r in range(nk):
        for c in range(nk):
            mean[r] -= cov[r, c] * g[c]
    for k in range(_NS):
        cov[k, k] += drift_var[k]
    L_new = np.linalg.inv(cov)
    return 0.5 * (L_new + L_new.T), mean


def arrow_solve(H: np.ndarray, g: np.ndarray) -> np.ndarray:
    """x (P,) with H x = g for the window's H (P, P) (module docstring).

    Raises:
        numpy.linalg.LinAlgError: a pivot is singular.
    """
    X, ok = _arrow_solve(np.ascontiguousarray(H, dtype=float), np.asarray(g, float).reshape(-1, 1))
    if not ok:
        raise np.linalg.LinAlgError("singular window information")
    return X[:, 0]


def theta_variances(H: np.ndarray) -> np.ndarray:
    """(N,) each frame's diag(H^-1) at its theta, rad^2, for the window's symmetric H.

    Raises:
        numpy.linalg.LinAlgError: a pivot is singular.
    """
    var, ok = _theta_variances(np.ascontiguousarray(H, dtype=float))
    if not ok:
        raise np.linalg.LinAlgError("singular window information")
    return var
