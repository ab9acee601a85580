"""Write ``imubench/estimators/classical/_ekf_steps.py``: the EKF's predict and update steps as
straight-line scalar code (issue 17).

The steps carry the state as one tuple of 35 floats, ``(q_w, q_x, q_y, q_z, b_x, b_y, b_z)`` and
the upper triangle of the symmetric covariance ``P`` row by row (``p00, p01, …, p06, p11, …,
p66``), so numba keeps it in registers: no arrays, no loads and stores through pointers that
might alias, no loops. The known zero and identity blocks are left out, and the accelerometer
update is specialised to its measurement ``q* ⊗ e_z ⊗ q`` (``dy = 0``, ``dz = 1``). The predict
step's products are the array kernel's (``benchmarks/baselines.py``, ``ekf_kernel_arrays``) term by
term in the same order. The updates' covariance step is the Joseph form multiplied out,
``P − K Cᵀ + (K S − C) Kᵀ`` (:func:`joseph`): the same value as the array kernel's
``(I − K H) P (I − K H)ᵀ + K R Kᵀ`` for any gain, in 474 instead of 735 multiplications for the
accelerometer update and 143 instead of 460 for the heading update; it rounds differently
(≤ 1e-11 in q against the array kernel, tested).

Usage: ``python tools/gen_ekf_steps.py`` (rewrite the module) or ``--check`` (exit 1 when the
module is not what this script writes; ``tests/estimators/test_ekf_steps.py`` runs it).
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

TARGET = Path(__file__).resolve().parents[1] / "imubench" / "estimators" / "classical" / "_ekf_steps.py"
WIDTH = 116  # ruff's 120 less some margin

#: a matrix entry: (sign, name); sign -1 means the entry is ``-name``
Entry = tuple[int, str]


def p(i: int, j: int) -> Entry:
    """``P[i, j]`` of the symmetric covariance: its upper-triangle local."""
    return 1, f"p{min(i, j)}{max(i, j)}"


P_NAMES = [p(i, j)[1] for i in range(7) for j in range(i, 7)]
STATE = ["w", "qx", "qy", "qz", "bx", "by", "bz"] + P_NAMES


def dot(pairs: list[tuple[Entry, Entry]]) -> str:
    """``a0 b0 + a1 b1 + …`` summed left to right; a negative entry turns ``+`` into ``-``
    (``x + (−a) b`` and ``x − a b`` round alike)."""
    out = ""
    for (sa, a), (sb, b) in pairs:
        neg = sa * sb < 0
        term = f"{a} * {b}"
        out = (f"-{term}" if neg else term) if not out else f"{out} {'-' if neg else '+'} {term}"
    return out


def assign(name: str, expr: str, indent: str = "    ") -> list[str]:
    """``name = expr``, wrapped in parentheses before a top-level ``+``/``-`` when too long."""
    line = f"{indent}{name} = {expr}"
    if len(line) <= WIDTH:
        return [line]
    pieces, depth = [], 0  # the terms, each with the operator in front of it
    for tok in expr.split(" "):
        if not pieces or (depth == 0 and tok in ("+", "-")):
            pieces.append(tok)
        else:
            pieces[-1] += " " + tok
        depth += tok.count("(") - tok.count(")")
    lead = f"{indent}{name} = ("
    lines, cur = [], lead + pieces[0]
    for piece in pieces[1:]:
        if len(cur) + 1 + len(piece) > WIDTH:
            lines.append(cur)
            cur = " " * len(lead) + piece
        else:
            cur = f"{cur} {piece}"
    return lines + [cur + ")"]


def tuple_lines(names: list[str], head: str, tail: str = "") -> list[str]:
    """``head(a, b, c…)tail`` wrapped after commas (``head`` starts with the indentation)."""
    lines, cur = [], f"{head}("
    pad = " " * len(cur)
    for k, n in enumerate(names):
        piece = n + ("," if k < len(names) - 1 else f"){tail}")
        if len(cur) + 1 + len(piece) > WIDTH:
            lines.append(cur)
            cur = pad + piece
        else:
            cur = cur + piece if cur.endswith("(") else f"{cur} {piece}"
    return lines + [cur]


def unpack(names: list[str]) -> list[str]:
    """``(a, b, c…) = s``."""
    return tuple_lines(names, "    ", " = s")


def pack(names: list[str]) -> list[str]:
    """``return (a, b, c…)``."""
    return tuple_lines(names, "    return ")


def joseph(nz: int, K: list[list[Entry]], C: list[list[Entry]], S: list[list[Entry]]) -> list[str]:
    """The end of an update with ``nz`` rows (filterpy's equations, Joseph form): ``x += K y``,
    then ``P = (I − K H) P (I − K H)ᵀ + K R Kᵀ`` as ``P = T + V Kᵀ`` with ``T = P − K Cᵀ`` and
    ``V = K S − C`` (``C = P Hᵀ`` and ``S = H C + R``, as the update computed them).
    Multiplied out, that is ``P − K Cᵀ − C Kᵀ + K S Kᵀ``: the Joseph form for whatever gain ``K``
    was computed, not only the optimal one (for which ``V = 0`` and it reduces to the short
    form ``P − K Cᵀ``); an error δK of the gain changes ``P`` by ``δK S δKᵀ`` only. ``q`` is
    renormalised."""
    ys = [(1, f"y{j}") for j in range(nz)]
    L = ["    # x += K y"]
    for i in range(7):
        L += assign(STATE[i], f"{STATE[i]} + " + (f"({dot(list(zip(K[i], ys, strict=True)))})" if nz > 1
                                                   else dot([(K[i][0], ys[0])])))
    L.append("    # V = K S − C: the residual of the gain equation K S = C")
    for i in range(7):
        for m in range(nz):
            s = dot([(K[i][l], S[l][m]) for l in range(nz)])
            L += assign(f"v{i}{m}", f"{s} - {C[i][m][1]}")
    L.append("    # P = (P − K Cᵀ) + V Kᵀ (upper triangle)")
    for i in range(7):
        for j in range(i, 7):
            kc = dot([(K[i][m], C[j][m]) for m in range(nz)])
            vk = dot([((1, f"v{i}{m}"), K[j][m]) for m in range(nz)])
            L += assign(p(i, j)[1], f"{p(i, j)[1]} - ({kc}) + ({vk})" if nz > 1 else f"{p(i, j)[1]} - {kc} + {vk}")
    L += ["    n = math.sqrt(w * w + qx * qx + qy * qy + qz * qz)",
          "    w, qx, qy, qz = w / n, qx / n, qy / n, qz / n"]
    return L


def predict() -> list[str]:
    A = [[(1, "dw"), (-1, "ddx"), (-1, "ddy"), (-1, "ddz")], [(1, "ddx"), (1, "dw"), (1, "ddz"), (-1, "ddy")],
         [(1, "ddy"), (-1, "ddz"), (1, "dw"), (1, "ddx")], [(1, "ddz"), (1, "ddy"), (-1, "ddx"), (1, "dw")]]
    B = [[(1, f"b{i}{j}") for j in range(3)] for i in range(4)]
    Bv = [["-qx * hh", "-qy * hh", "-qz * hh"], ["w * hh", "-qz * hh", "qy * hh"],
          ["qz * hh", "w * hh", "-qx * hh"], ["-qy * hh", "qx * hh", "w * hh"]]
    L = ['def predict(s, gx, gy, gz, h, sg, sb):  # pragma: no cover - compiled',
         '    """Propagate the state over ``h`` s with the gyroscope sample (gx, gy, gz) rad/s: ``q ⊗ δ``',
         '    renormalised, ``P = F P Fᵀ + Q`` with ``F = [[A, B], [0, I]]``, ``A = M(δ)``,',
         '    ``B = −h/2 Ξ(q)`` and ``Q = diag(σ_g²/h B Bᵀ, σ_b² h I)`` (``sg`` rad/s/√Hz, ``sb``',
         '    rad/s/√s)."""']
    L += unpack(STATE)
    L += ["    dw, ddx, ddy, ddz = exp_half_step(gx - bx, gy - by, gz - bz, h)", "    hh = -0.5 * h"]
    for i in range(4):
        L.append("    " + ", ".join(f"b{i}{j}" for j in range(3)) + " = " + ", ".join(Bv[i]))
    L.append("    # FP = F P, rows 0-3 (rows 4-6 are P's own)")
    F = [A[i] + B[i] for i in range(4)]
    for i in range(4):
        for j in range(7):
            L += assign(f"f{i}{j}", dot([(F[i][m], p(m, j)) for m in range(7)]))
    L.append("    qg = sg * sg / h")
    L.append("    # P = FP Fᵀ + Q: the quaternion block; FP's bias columns above it; the bias block + σ_b² h I")
    for i in range(4):
        for j in range(i, 4):
            s = dot([((1, f"f{i}{m}"), F[j][m]) for m in range(7)])
            L += assign(p(i, j)[1], f"{s} + qg * ({dot([(B[i][m], B[j][m]) for m in range(3)])})")
    for i in range(4):
        lhs, rhs = (", ".join(f"{a}{i}{j}" for j in range(4, 7)) for a in ("p", "f"))
        L.append(f"    {lhs} = {rhs}")
    for i in range(4, 7):
        L.append(f"    {p(i, i)[1]} = {p(i, i)[1]} + sb * sb * h")
    L += ["    # x⁻: q ⊗ δ, renormalised",
          "    nw = w * dw - qx * ddx - qy * ddy - qz * ddz",
          "    nx = w * ddx + qx * dw + qy * ddz - qz * ddy",
          "    ny = w * ddy - qx * ddz + qy * dw + qz * ddx",
          "    nz = w * ddz + qx * ddy - qy * ddx + qz * dw",
          "    n = math.sqrt(nw * nw + nx * nx + ny * ny + nz * nz)",
          "    w, qx, qy, qz = nw / n, nx / n, ny / n, nz / n"]
    return L + pack(STATE)


def accel_update() -> list[str]:
    # H = ∂h/∂q of h(q) = q* ⊗ e_z ⊗ q = (2(xz − wy), 2(yz + wx), w² − x² − y² + z²)
    H = [[(-1, "hy"), (1, "hz"), (-1, "hw"), (1, "hx")], [(1, "hx"), (1, "hw"), (1, "hz"), (1, "hy")],
         [(1, "hw"), (-1, "hx"), (-1, "hy"), (1, "hz")]]
    C = [[(1, f"c{i}{j}") for j in range(3)] for i in range(7)]
    K = [[(1, f"k{i}{j}") for j in range(3)] for i in range(7)]
    L = ['def accel_update(s, zx, zy, zz, r):  # pragma: no cover - compiled',
         '    """The accelerometer update with the unit measurement (zx, zy, zz) (sensor frame) and',
         '    ``R = r I``: ``h(q) = q* ⊗ e_z ⊗ q``, ``S = H P Hᵀ + R``, ``K = P Hᵀ S⁻¹``, then the Joseph end."""']
    L += unpack(STATE)
    L += ["    h0 = 2.0 * (qx * qz - w * qy)", "    h1 = 2.0 * (qy * qz + w * qx)",
          "    h2 = w * w - qx * qx - qy * qy + qz * qz",
          "    # H = [[-hy, hz, -hw, hx], [hx, hw, hz, hy], [hw, -hx, -hy, hz]] (zero in the bias columns)",
          "    hw, hx, hy, hz = 2.0 * w, 2.0 * qx, 2.0 * qy, 2.0 * qz",
          "    # C = P Hᵀ (7, 3)"]
    for i in range(7):
        for j in range(3):
            L += assign(f"c{i}{j}", dot([(p(i, m), H[j][m]) for m in range(4)]))
    L.append("    # S = H C + R")
    for i in range(3):
        for j in range(3):
            L += assign(f"s{i}{j}", dot([(H[i][m], C[m][j]) for m in range(4)]) + (" + r" if i == j else ""))
    L += ["    # S⁻¹ (adjugate)",
          "    a00 = s11 * s22 - s12 * s21",
          "    a01 = s12 * s20 - s10 * s22",
          "    a02 = s10 * s21 - s11 * s20",
          "    det = s00 * a00 + s01 * a01 + s02 * a02",
          "    i00, i10, i20 = a00 / det, a01 / det, a02 / det",
          "    i01 = (s02 * s21 - s01 * s22) / det",
          "    i11 = (s00 * s22 - s02 * s20) / det",
          "    i21 = (s01 * s20 - s00 * s21) / det",
          "    i02 = (s01 * s12 - s02 * s11) / det",
          "    i12 = (s02 * s10 - s00 * s12) / det",
          "    i22 = (s00 * s11 - s01 * s10) / det",
          "    # K = C S⁻¹ (7, 3)"]
    for i in range(7):
        for j in range(3):
            L += assign(f"k{i}{j}", dot([(C[i][m], (1, f"i{m}{j}")) for m in range(3)]))
    L += ["    y0, y1, y2 = zx - h0, zy - h1, zz - h2"]
    return L + joseph(3, K, C, [[(1, f"s{i}{j}") for j in range(3)] for i in range(3)]) + pack(STATE)


def heading_update() -> list[str]:
    H = [[(1, f"h{j}") for j in range(4)]]
    K = [[(1, f"k{i}")] for i in range(7)]
    C = [[(1, f"c{i}")] for i in range(7)]
    L = ['def heading_update(s, mx, my, mz, rm):  # pragma: no cover - compiled',
         '    """The scalar heading update with the unit field (mx, my, mz) (sensor frame),',
         '    ``R = rm / (u² + v²)`` and the tilt-decoupled ``H = (2z, 2y, −2x, −2w, 0, 0, 0)``; the',
         '    state unchanged when the field is (nearly) vertical."""']
    L += unpack(STATE)
    L += ["    u = (1.0 - 2.0 * (qy * qy + qz * qz)) * mx + 2.0 * (qx * qy - w * qz) * my"
          " + 2.0 * (qx * qz + w * qy) * mz",
          "    v = 2.0 * (qx * qy + w * qz) * mx + (1.0 - 2.0 * (qx * qx + qz * qz)) * my"
          " + 2.0 * (qy * qz - w * qx) * mz",
          "    n2 = u * u + v * v",
          "    if n2 <= HORIZONTAL_EPS:",
          "        return s",
          "    h0, h1, h2, h3 = 2.0 * qz, 2.0 * qy, -2.0 * qx, -2.0 * w",
          "    r = rm / n2",
          "    # C = P Hᵀ, S = H C + r, K = C / S"]
    for i in range(7):
        L += assign(f"c{i}", dot([(p(i, m), H[0][m]) for m in range(4)]))
    L += ["    s_ = h0 * c0 + h1 * c1 + h2 * c2 + h3 * c3 + r", "    si = 1.0 / s_"]
    L += [f"    k{i} = c{i} * si" for i in range(7)]
    L += ["    y0 = -math.atan2(u, v)"]
    return L + joseph(1, K, C, [[(1, "s_")]]) + pack(STATE)


def initial_state() -> list[str]:
    vals = ["qw", "qx", "qy", "qz", "0.0", "0.0", "0.0"]
    for i in range(7):
        for j in range(i, 7):
            vals.append(("vq" if i < 4 else "vb") if i == j else "0.0")
    return (['def initial_state(qw, qx, qy, qz, vq, vb):  # pragma: no cover - compiled',
             '    """The state at a trial\'s start: attitude q, zero bias, ``P = diag(vq I₄, vb I₃)``."""']
            + pack(vals))


HEADER = '''"""The EKF's steps as straight-line scalar code. GENERATED by tools/gen_ekf_steps.py: edit that
script and run it, never this file.

The state is one tuple of 35 floats: ``(q_w, q_x, q_y, q_z, b_x, b_y, b_z)`` (attitude sensor -> ENU,
gyroscope bias rad/s) and the upper triangle of the symmetric 7 × 7 covariance row by row
(``p00, p01, …, p06, p11, …, p66``). The equations are those of ``ekf.py``'s docstring; the
products skip the known zero and identity blocks of ``F`` and ``H``; the updates' covariance
step is the Joseph form multiplied out, ``P − K Cᵀ + (K S − C) Kᵀ`` with ``C = P Hᵀ``.
"""
from __future__ import annotations

import math

from ...core.jit import njit
from ._common import exp_half_step

#: squared horizontal fraction of the field below which no heading update is made (ekf.py re-exports it)
HORIZONTAL_EPS = 1e-6

STEP = njit(fastmath=False, error_model="numpy", inline="always")
'''


def render() -> str:
    parts = [HEADER]
    for fn in (initial_state, predict, accel_update, heading_update):
        parts.append("\n\n@STEP\n" + "\n".join(fn()) + "\n")
    return "".join(parts)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true", help="exit 1 when the module differs from what this writes")
    args = ap.parse_args(argv)
    text = render()
    if args.check:
        same = TARGET.is_file() and TARGET.read_text(encoding="utf-8") == text
        if not same:
            print(f"{TARGET} is not what {Path(__file__).name} writes: run it", file=sys.stderr)
        return 0 if same else 1
    TARGET.write_text(text, encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
