"""Numba inference kernel of the GRU-gated complementary filter (:class:`.networks.GatedCF`).

The same recursion as the torch module, in float64, one sample at a time, for fast inference on
long trials (the torch module loops in Python, which suits training on short sequences).
"""
from __future__ import annotations

import math

import numpy as np

from ...core.jit import njit
from .averages import butterworth2

__all__ = ["gatedcf_run"]


@njit(fastmath=False)
def _sigmoid(x):  # pragma: no cover - compiled
    return 1.0 / (1.0 + math.exp(-x))


@njit(fastmath=False)
def _qmul(a, b, out):  # pragma: no cover - compiled
    out[0] = a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3]
    out[1] = a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2]
    out[2] = a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1]
    out[3] = a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0]


@njit(fastmath=False)
def _exp_rotvec(rx, ry, rz, out):  # pragma: no cover - compiled
    a2 = rx * rx + ry * ry + rz * rz
    a = math.sqrt(a2)
    k = 0.5 - a2 / 48.0 if a < 1e-4 else math.sin(0.5 * a) / a
    out[0] = math.cos(0.5 * a)
    out[1] = k * rx
    out[2] = k * ry
    out[3] = k * rz


@njit(fastmath=False)
def _rotate(q, v, out):  # pragma: no cover - compiled
    w, x, y, z = q[0], q[1], q[2], q[3]
    tx = 2.0 * (y * v[2] - z * v[1])
    ty = 2.0 * (z * v[0] - x * v[2])
    tz = 2.0 * (x * v[1] - y * v[0])
    out[0] = v[0] + w * tx + (y * tz - z * ty)
    out[1] = v[1] + w * ty + (z * tx - x * tz)
    out[2] = v[2] + w * tz + (x * ty - y * tx)


@njit(fastmath=False)
def gatedcf_run(acc, gyr, dt, w_ih, w_hh, b_ih, b_hh, w_head, b_head, cfg, acc_scale, dt_scale,
                q, a_lp, h, bias, g_lp, s_lp, t_rest, t_mem):  # pragma: no cover - compiled
    """Run the filter over (N, 3) acc m/s², gyr rad/s, dt (N,) s from state
    ``(q, a_lp, h, bias, g_lp, s_lp, t_rest, t_mem)`` (modified in place; ``t_rest``, ``t_mem``
    1-element arrays; ``a_lp`` (3,), or (12,) = outputs y[k-1], y[k-2] and inputs x[k-1], x[k-2]
    of the second-order low-pass when ``lp_order`` is 2). ``cfg`` = ``[tau_acc, max_rate,
    max_bias, max_ki, tau_rest, rest_gyr, rest_acc, rest_time, rest_memory, bias_forget, lp_order]``.
    Returns (N, 4) sensor -> earth quaternions (heading not yet removed)."""
    tau_acc, max_rate, max_bias, max_ki, tau_rest = cfg[0], cfg[1], cfg[2], cfg[3], cfg[4]
    rest_gyr, rest_acc, rest_time, rest_memory, bias_forget = cfg[5], cfg[6], cfg[7], cfg[8], cfg[9]
    second = cfg[10] == 2.0
    b0, a1, a2, beta, b_r = 0.0, 0.0, 0.0, 0.0, 0.0
    d_coef = -1.0                       # the dt the low-pass coefficients were computed for
    n = acc.shape[0]
    H = h.shape[0]
    n_in = w_ih.shape[1]
    out = np.empty((n, 4))
    x = np.empty(n_in)
    gi = np.empty(3 * H)
    gh = np.empty(3 * H)
    o = np.empty(3)
    dq = np.empty(4)
    qc = np.empty(4)
    tmp = np.empty(4)
    a_e = np.empty(3)
    v = np.empty(3)
    es = np.empty(3)
    y = np.empty(3)
    for k in range(n):
        d = dt[k]
        _exp_rotvec((gyr[k, 0] - bias[0]) * d, (gyr[k, 1] - bias[1]) * d, (gyr[k, 2] - bias[2]) * d, dq)
        _qmul(q, dq, tmp)
        nq = math.sqrt(tmp[0] ** 2 + tmp[1] ** 2 + tmp[2] ** 2 + tmp[3] ** 2)
        for i in range(4):
            q[i] = tmp[i] / nq
        _rotate(q, acc[k], a_e)
        if d != d_coef:  # the low-passes' coefficients, once per change of dt (a tan or exp each)
            if second:
                b0, a1, a2 = butterworth2(d, tau_acc)
            else:
                beta = 1.0 - math.exp(-d / tau_acc)
            b_r = 1.0 - math.exp(-d / tau_rest)
            d_coef = d
        if second:  # Butterworth, direct form I (networks._butter2 in torch)
            for i in range(3):
                y[i] = b0 * (a_e[i] + 2.0 * a_lp[6 + i] + a_lp[9 + i]) - a1 * a_lp[i] - a2 * a_lp[3 + i]
            for i in range(3):
                a_lp[9 + i] = a_lp[6 + i]
                a_lp[6 + i] = a_e[i]
                a_lp[3 + i] = a_lp[i]
                a_lp[i] = y[i]
        else:
            for i in range(3):
                a_lp[i] += beta * (a_e[i] - a_lp[i])
                y[i] = a_lp[i]
        nl = max(math.sqrt(y[0] ** 2 + y[1] ** 2 + y[2] ** 2), 1e-9)
        ux, uy, uz = y[0] / nl, y[1] / nl, y[2] / nl
        # error rotation vector: axis u × e_z = (uy, -ux, 0), |axis| = sin θ
        sin_t = math.sqrt(uy * uy + ux * ux)
        f = math.atan2(sin_t, uz) / max(sin_t, 1e-12)
        ex, ey = uy * f, -ux * f
        dg2 = 0.0
        da2 = 0.0
        for i in range(3):
            g_lp[i] += b_r * (gyr[k, i] - g_lp[i])
            s_lp[i] += b_r * (acc[k, i] - s_lp[i])
            dg2 += (gyr[k, i] - g_lp[i]) ** 2
            da2 += (acc[k, i] - s_lp[i]) ** 2
        dev_g, dev_a = math.sqrt(dg2), math.sqrt(da2)
        t_rest[0] = t_rest[0] + d if (dev_g < rest_gyr and dev_a < rest_acc) else 0.0
        rest = 1.0 if t_rest[0] >= rest_time else 0.0
        na = math.sqrt(acc[k, 0] ** 2 + acc[k, 1] ** 2 + acc[k, 2] ** 2)
        dev = math.sqrt((a_e[0] - y[0]) ** 2 + (a_e[1] - y[1]) ** 2 + (a_e[2] - y[2]) ** 2)
        for i in range(3):
            x[i] = acc[k, i] * acc_scale
            x[3 + i] = gyr[k, i]
        x[6] = d * dt_scale
        x[7], x[8], x[9] = ux, uy, uz
        x[10] = na * acc_scale - 1.0
        x[11] = dev * acc_scale
        x[12] = dev_g
        x[13] = dev_a * acc_scale
        x[14] = rest
        for j in range(3 * H):
            s1 = b_ih[j]
            for i in range(n_in):
                s1 += w_ih[j, i] * x[i]
            gi[j] = s1
            s2 = b_hh[j]
            for i in range(H):
                s2 += w_hh[j, i] * h[i]
            gh[j] = s2
        for j in range(H):
            r = _sigmoid(gi[j] + gh[j])
            z = _sigmoid(gi[H + j] + gh[H + j])
            nn_ = math.tanh(gi[2 * H + j] + r * gh[2 * H + j])
            h[j] = (1.0 - z) * nn_ + z * h[j]
        for j in range(3):
            s = b_head[j]
            for i in range(H):
                s += w_head[j, i] * h[i]
            o[j] = s
        rate = max_rate * _sigmoid(o[0])
        if rest > 0.0:
            t_mem[0] = min(t_mem[0] + d, rest_memory)
        else:
            t_mem[0] = t_mem[0] * math.exp(-d / bias_forget)
        k_rest = rest * _sigmoid(o[1]) * d / max(t_mem[0], 1e-9)
        k_i = max_ki * _sigmoid(o[2])
        qc[0], qc[1], qc[2], qc[3] = q[0], -q[1], -q[2], -q[3]
        v[0], v[1], v[2] = ex, ey, 0.0
        _rotate(qc, v, es)
        for i in range(3):
            b = bias[i] + k_rest * (g_lp[i] - bias[i]) - k_i * d * es[i]
            bias[i] = min(max(b, -max_bias), max_bias)
        c = 1.0 - math.exp(-rate * d)
        _exp_rotvec(ex * c, ey * c, 0.0, dq)
        _qmul(dq, q, tmp)
        nq = math.sqrt(tmp[0] ** 2 + tmp[1] ** 2 + tmp[2] ** 2 + tmp[3] ** 2)
        for i in range(4):
            q[i] = tmp[i] / nq
        for j in range(0, a_lp.shape[0], 3):  # every stored vector of the low-pass, into the new frame
            for i in range(3):
                v[i] = a_lp[j + i]
            _rotate(dq, v, es)
            for i in range(3):
                a_lp[j + i] = es[i]
        for i in range(4):
            out[k, i] = q[i]
    return out
