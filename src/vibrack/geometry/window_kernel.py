"""Compiled inner loops of the sequence estimator: the window's reprojection term and
one frame's local term, point by point (``window_terms`` and ``window_prior`` state the
model; these are its arithmetic, compiled by Numba because the window is small, so the
per-call cost of array operations, not the flops, set the solver's time).

Conventions as ``window_terms``: a keypoint's camera-frame position X = R_b Y, its pixel
u = f X_xy / X_z + c, the whitened residual e = sqrt(conf) (u - obs) / sigma_j and the
Cauchy kernel rho(e) = k^2 log(1 + |e|^2 / k^2), IRLS weight 1 / (1 + |e|^2 / k^2).
Functions are compiled on first use and cached beside this file.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def right_jacobian_so3(w):
    """J_r(w) (3, 3): exp([w + dw]x) = exp([w]x) exp([J_r dw]x) to first order."""
    th = np.sqrt(w[0] * w[0] + w[1] * w[1] + w[2] * w[2])
    W = np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])
    if th < 1e-8:
        return np.eye(3) - 0.5 * W
    return np.eye(3) - (1 - np.cos(th)) / th**2 * W + (th - np.sin(th)) / th**3 * (W @ W)


@njit(cache=True)
def window_kernel(xy, conf, mount, cuboid, frame_w, Rb, omega, f, c, d, x, sigma, k2, behind_cost,
                  min_depth):  # fmt: skip
    """The window's reprojection term at (s, x) over N frames of 10 keypoints.

    Args: xy (N, 10, 2) px, conf (N, 10) (0: not seen), mount (2, 3) mount frame,
    cuboid (8, 3) rack frame, frame_w (N,), Rb (3, 3) mount -> camera, omega (3,) its
    rotation vector from R_b0, f px, c (2,) px, d m, x (N, 3) (theta rad, a, b m),
    sigma (10,) px, k2 the squared Cauchy scale, the cost of a seen point behind the
    camera and the least depth (m).

    Returns: H_ss (7, 7), H_sl (N, 7, 3), H_ll (N, 3, 3), g_s (7,), g_l (N, 3), the cost 0.5 sum_i w_i sum_j rho, the IRLS weights (N, 10) and
    the pixel residuals (N, 10, 2), both 0 where a point is not seen or is behind.
    """
    N = x.shape[0]
    Jr = right_jacobian_so3(omega)
    H_ss = np.zeros((7, 7))
    H_sl = np.zeros((N, 7, 3))
    H_ll = np.zeros((N, 3, 3))
    g_s = np.zeros(7)
    g_l = np.zeros((N, 3))
    weights = np.zeros((N, 10))
    r_out = np.zeros((N, 10, 2))
    Y = np.zeros(3)
    dY = np.zeros(3)
    Js = np.zeros((2, 7))
    Jl = np.zeros((2, 3))
    AR = np.zeros((2, 3))
    YxJ = np.zeros((3, 3))
    cost = 0.0
    for i in range(N):
        ct, st = np.cos(x[i, 0]), np.sin(x[i, 0])
        frame_cost = 0.0
        for j in range(10):
            if conf[i, j] <= 0.0:
                continue
            if j < 2:
                Y[0], Y[1], Y[2] = mount[j, 0] + d, mount[j, 1] + x[i, 1], mount[j, 2] + x[i, 2]
                dY[0], dY[1], dY[2] = 0.0, 0.0, 0.0
            else:
                P = cuboid[j - 2]
                Y[0] = ct * P[0] - st * P[1] + d
                Y[1] = st * P[0] + ct * P[1] + x[i, 1]
                Y[2] = P[2] + x[i, 2]
                dY[0], dY[1], dY[2] = -st * P[0] - ct * P[1], ct * P[0] - st * P[1], 0.0
            X0 = Rb[0, 0] * Y[0] + Rb[0, 1] * Y[1] + Rb[0, 2] * Y[2]
            X1 = Rb[1, 0] * Y[0] + Rb[1, 1] * Y[1] + Rb[1, 2] * Y[2]
            X2 = Rb[2, 0] * Y[0] + Rb[2, 1] * Y[1] + Rb[2, 2] * Y[2]
            if min_depth >= X2:
                frame_cost += behind_cost
                continue
            iz = 1.0 / X2
            rx, ry = f * X0 * iz, f * X1 * iz
            px, py = rx + c[0] - xy[i, j, 0], ry + c[1] - xy[i, j, 1]
            sw = np.sqrt(conf[i, j]) / sigma[j]
            e2 = (px * px + py * py) * sw * sw
            frame_cost += k2 * np.log1p(e2 / k2)
            w = 1.0 / (1.0 + e2 / k2)
            weights[i, j] = w
            r_out[i, j, 0], r_out[i, j, 1] = px, py
            # d u / d Y = A R_b with A = [[f/z, 0, -rx/z], [0, f/z, -ry/z]]
            for m in range(3):
                AR[0, m] = (f * Rb[0, m] - rx * Rb[2, m]) * iz
                AR[1, m] = (f * Rb[1, m] - ry * Rb[2, m]) * iz
            # -[Y]x J_r: the rotation's columns
            for m in range(3):
                YxJ[0, m] = Y[2] * Jr[1, m] - Y[1] * Jr[2, m]
                YxJ[1, m] = -Y[2] * Jr[0, m] + Y[0] * Jr[2, m]
                YxJ[2, m] = Y[1] * Jr[0, m] - Y[0] * Jr[1, m]
            for r in range(2):
                Js[r, 0] = rx if r == 0 else ry
                Js[r, 1] = 1.0 if r == 0 else 0.0
                Js[r, 2] = 0.0 if r == 0 else 1.0
                for m in range(3):
                    Js[r, 3 + m] = (
                        AR[r, 0] * YxJ[0, m] + AR[r, 1] * YxJ[1, m] + AR[r, 2] * YxJ[2, m]
                    )
                Js[r, 6] = AR[r, 0]
                Jl[r, 0] = AR[r, 0] * dY[0] + AR[r, 1] * dY[1]
                Jl[r, 1] = AR[r, 1]
                Jl[r, 2] = AR[r, 2]
            scale = sw * sw * w * frame_w[i]
            for r in range(2):
                res = px if r == 0 else py
                for a in range(7):
                    sa = scale * Js[r, a]
                    g_s[a] += sa * res
                    for b in range(7):
                        H_ss[a, b] += sa * Js[r, b]
                    for b in range(3):
                        H_sl[i, a, b] += sa * Jl[r, b]
                for a in range(3):
                    la = scale * Jl[r, a]
                    g_l[i, a] += la * res
                    for b in range(3):
                        H_ll[i, a, b] += la * Jl[r, b]
        cost += frame_w[i] * frame_cost
    return H_ss, H_sl, H_ll, g_s, g_l, 0.5 * cost, weights, r_out


@njit(cache=True)
def local_kernel(A, B, C, Da, Db, f, c, obs, sw, k2, x, min_depth, behind_cost, prev, has_prev,
                 hold, move, centre, share):  # fmt: skip
    """One frame's data term at a fixed camera (``window_prior.LocalProblem``): seen
    points X = cos(theta) A + sin(theta) B + C + a Da + b Db, A, B, C (n, 3) camera
    frame, Da, Db (3,), f px, c (2,) px, obs (n, 2) px, sw (n,) sqrt(conf) / sigma per
    px, x = (theta rad, a, b m); with ``has_prev`` plus the motion prior's step from
    ``prev`` (3,) (scales hold, move (3,), the steps' centres (3,), move share).
    Returns (cost, H (3, 3), g (3,))."""
    n = A.shape[0]
    ct, st = np.cos(x[0]), np.sin(x[0])
    H = np.zeros((3, 3))
    g = np.zeros(3)
    J = np.zeros((2, 3))
    D = np.zeros((3, 3))  # d X / d (theta, a, b), coordinates by rows
    for m in range(3):
        D[m, 1], D[m, 2] = Da[m], Db[m]
    cost = 0.0
    for j in range(n):
        X0 = ct * A[j, 0] + st * B[j, 0] + C[j, 0] + x[1] * Da[0] + x[2] * Db[0]
        X1 = ct * A[j, 1] + st * B[j, 1] + C[j, 1] + x[1] * Da[1] + x[2] * Db[1]
        X2 = ct * A[j, 2] + st * B[j, 2] + C[j, 2] + x[1] * Da[2] + x[2] * Db[2]
        if min_depth >= X2:
            cost += behind_cost
            continue
        iz = 1.0 / X2
        rx, ry = X0 * iz, X1 * iz
        e0 = (f * rx + c[0] - obs[j, 0]) * sw[j]
        e1 = (f * ry + c[1] - obs[j, 1]) * sw[j]
        e2 = e0 * e0 + e1 * e1
        cost += k2 * np.log1p(e2 / k2)
        w = 1.0 / (1.0 + e2 / k2)
        for m in range(3):
            D[m, 0] = ct * B[j, m] - st * A[j, m]
        kz = f * iz * sw[j]
        for p in range(3):
            J[0, p] = kz * (D[0, p] - rx * D[2, p])
            J[1, p] = kz * (D[1, p] - ry * D[2, p])
        for p in range(3):
            g[p] += w * (J[0, p] * e0 + J[1, p] * e1)
            for q in range(3):
                H[p, q] += w * (J[0, p] * J[0, q] + J[1, p] * J[1, q])
    if not has_prev:
        return 0.5 * cost, H, g
    motion = 0.0
    for k in range(3):
        dk = x[k] - prev[k] - centre[k]
        ck, wk, _ = step_terms(dk, hold[k], move[k], share)
        motion += ck
        H[k, k] += wk
        g[k] += wk * dk
    return 0.5 * cost + motion, H, g


@njit(cache=True)
def step_terms(d, g_hold, g_move, share):
    """(cost, IRLS curvature w, Fisher information) of one step component d under the
    motion prior's Cauchy mixture of scales g_hold, g_move and move share ``share``
    (``motion_prior``'s formulas)."""
    d2 = d * d
    gh2 = g_hold * g_hold
    if share <= 0.0:
        return np.log1p(d2 / gh2), 2.0 / (gh2 + d2), 0.5 / gh2
    gm2 = g_move * g_move
    part_hold = (1.0 - share) / (g_hold * (1.0 + d2 / gh2))
    part_move = share / (g_move * (1.0 + d2 / gm2))
    total = part_hold + part_move
    at_zero = (1.0 - share) / g_hold + share / g_move
    r = part_hold / total
    w = r * 2.0 / (gh2 + d2) + (1.0 - r) * 2.0 / (gm2 + d2)
    return np.log(at_zero / total), w, r * 0.5 / gh2 + (1.0 - r) * 0.5 / gm2


@njit(cache=True)
def motion_kernel(d, hold, move, share):
    """``step_terms`` over steps d (M, 3) with scales hold, move (M, 3): three (M, 3)."""
    cost, w, fisher = np.empty_like(d), np.empty_like(d), np.empty_like(d)
    for i in range(d.shape[0]):
        for k in range(3):
            cost[i, k], w[i, k], fisher[i, k] = step_terms(d[i, k], hold[i, k], move[i, k], share)
    return cost, w, fisher


@njit(cache=True)
def profile_kernel(A, B, C, Da, Db, f, c, obs, sw, k2, min_depth, thetas, ab0, prev, has_prev,
                   hold, move, share, steps):  # fmt: skip
    """F(theta) (K,) of ``theta_profile.profile_cost``: for each theta of ``thetas``
    (K,) rad, the offsets (a, b) from ``ab0`` (2,) re-solved by ``steps`` Gauss-Newton
    steps on the data term (``local_kernel``'s arguments) plus, with ``has_prev``, the
    motion prior from ``prev`` (3,) of scales hold, move (3,); inf where a point is
    behind the camera."""
    K, n = thetas.shape[0], A.shape[0]
    out = np.empty(K)
    for kk in range(K):
        ct, st = np.cos(thetas[kk]), np.sin(thetas[kk])
        a, b = ab0[0], ab0[1]
        for step in range(steps + 1):
            data, behind = 0.0, False
            haa = hab = hbb = ga = gb = 0.0
            for j in range(n):
                X0 = ct * A[j, 0] + st * B[j, 0] + C[j, 0] + a * Da[0] + b * Db[0]
                X1 = ct * A[j, 1] + st * B[j, 1] + C[j, 1] + a * Da[1] + b * Db[1]
                X2 = ct * A[j, 2] + st * B[j, 2] + C[j, 2] + a * Da[2] + b * Db[2]
                if min_depth >= X2:
                    behind = True
                    X2 = min_depth
                iz = 1.0 / X2
                rx, ry = X0 * iz, X1 * iz
                e0 = (f * rx + c[0] - obs[j, 0]) * sw[j]
                e1 = (f * ry + c[1] - obs[j, 1]) * sw[j]
                e2 = e0 * e0 + e1 * e1
                data += 0.5 * k2 * np.log1p(e2 / k2)
                w = 1.0 / (1.0 + e2 / k2)
                kz = f * iz * sw[j]
                ja0, ja1 = kz * (Da[0] - rx * Da[2]), kz * (Da[1] - ry * Da[2])
                jb0, jb1 = kz * (Db[0] - rx * Db[2]), kz * (Db[1] - ry * Db[2])
                haa += w * (ja0 * ja0 + ja1 * ja1)
                hab += w * (ja0 * jb0 + ja1 * jb1)
                hbb += w * (jb0 * jb0 + jb1 * jb1)
                ga += w * (ja0 * e0 + ja1 * e1)
                gb += w * (jb0 * e0 + jb1 * e1)
            motion = 0.0
            if has_prev:
                c0, _, _ = step_terms(thetas[kk] - prev[0], hold[0], move[0], share)
                c1, w1, _ = step_terms(a - prev[1], hold[1], move[1], share)
                c2, w2, _ = step_terms(b - prev[2], hold[2], move[2], share)
                motion = c0 + c1 + c2
                haa, hbb = haa + w1, hbb + w2
                ga, gb = ga + w1 * (a - prev[1]), gb + w2 * (b - prev[2])
            if step == steps:
                out[kk] = np.inf if behind else data + motion
                break
            det = haa * hbb - hab * hab
            if det > 1e-12:
                a, b = a - (hbb * ga - hab * gb) / det, b - (haa * gb - hab * ga) / det
    return out


@njit(cache=True)
def assemble_window(H_ss, H_sl, H_ll, g_s, g_l, step_w, steps):
    """The window's H (P, P) and gradient (P,), P = 7 + 3N, from the reprojection
    blocks (``window_kernel``'s) and the motion prior's IRLS curvature step_w (N - 1, 3)
    on the steps (N - 1, 3) between consecutive frames (block-tridiagonal in the
    frames)."""
    N = H_ll.shape[0]
    P = 7 + 3 * N
    H = np.zeros((P, P))
    g = np.zeros(P)
    H[:7, :7] = H_ss
    g[:7] = g_s
    for i in range(N):
        o = 7 + 3 * i
        H[:7, o : o + 3] = H_sl[i]
        H[o : o + 3, :7] = H_sl[i].T
        H[o : o + 3, o : o + 3] = H_ll[i]
        g[o : o + 3] = g_l[i]
    for i in range(N - 1):
        o = 7 + 3 * i
        for k in range(3):
            w = step_w[i, k]
            H[o + k, o + k] += w
            H[o + 3 + k, o + 3 + k] += w
            H[o + k, o + 3 + k] -= w
            H[o + 3 + k, o + k] -= w
            g[o + k] -= w * steps[i, k]
            g[o + 3 + k] += w * steps[i, k]
    return H, g


@njit(cache=True)
def window_posterior(xy, conf, mount, cuboid, frame_w, Rb, s, x, sigma, k2, behind_cost,
                     min_depth, hold, move, centre, share, L, gp, z0, pin_index, pin_at,
                     pin_k):  # fmt: skip
    """The window's whole posterior at (s (7,), x (N, 3)) for one Levenberg-Marquardt
    evaluation: term (1) (``window_kernel``'s arguments, the camera from s), term (2)
    on the steps between frames (scales hold, move and centres centre (N - 1, 3), move
    share), term (3) 1/2 dz' L dz + gp' dz with dz = (s, x_0) - z0 (L (10, 10)), and
    1/2 pin_k (z[pin_index] - pin_at)^2.  Returns (cost, H (P, P), g (P,), the IRLS
    weights (N, 10), the pixel residuals (N, 10, 2))."""
    H_ss, H_sl, H_ll, g_s, g_l, data, weights, r_out = window_kernel(
        xy, conf, mount, cuboid, frame_w, Rb, s[3:6].copy(), np.exp(s[0]), s[1:3].copy(),
        s[6], x, sigma, k2, behind_cost, min_depth,
    )  # fmt: skip
    N = x.shape[0]
    step_w = np.empty((max(N - 1, 0), 3))
    steps = np.empty((max(N - 1, 0), 3))
    motion = 0.0
    for i in range(N - 1):
        for k in range(3):
            dk = x[i + 1, k] - x[i, k] - centre[i, k]
            ck, wk, _ = step_terms(dk, hold[i, k], move[i, k], share)
            motion += ck
            step_w[i, k], steps[i, k] = wk, dk
    H, g = assemble_window(H_ss, H_sl, H_ll, g_s, g_l, step_w, steps)
    nz = L.shape[0]
    dz = np.empty(nz)
    for a in range(nz):
        dz[a] = (s[a] if a < 7 else x[0, a - 7]) - z0[a]
    prior = 0.0
    for a in range(nz):
        Ld = 0.0
        for b in range(nz):
            Ld += L[a, b] * dz[b]
            H[a, b] += L[a, b]
        prior += 0.5 * dz[a] * Ld + gp[a] * dz[a]
        g[a] += gp[a] + Ld
    zp = s[pin_index] if pin_index < 7 else x[(pin_index - 7) // 3, (pin_index - 7) % 3]
    H[pin_index, pin_index] += pin_k
    g[pin_index] += pin_k * (zp - pin_at)
    return data + motion + prior + 0.5 * pin_k * (zp - pin_at) ** 2, H, g, weights, r_out
