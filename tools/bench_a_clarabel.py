#!/usr/bin/env python3
"""Benchmark problem A (docs/benchmark-problem-a.md) solved the way the peer baseline in its
peer-timings table does: Python + clarabel, the dense formulation (450 variables:
p, v, a, j at knots 1..N and the snaps; 1209 rows), sequential convex programming that
linearises the obstacles at the previous iterate until the plan moves less than 1 mm
(converged, usually 2 QPs), clarabel's default settings.

    python3 tools/bench_a_clarabel.py [RUNS [auto|qdldl]]

Prints replans, path length and the warm-replan wall time (matrix build and solves)
median / p90 / p99 of each run. Needs numpy, scipy and clarabel (pip).
"""

import sys
import time

import clarabel
import numpy as np
from scipy import sparse

DT, N = 0.1, 30
P0, GOAL = np.array([0.0, 0.0, 1.0]), np.array([10.0, 0.0, 1.0])
LIM = [3.0, 5.0, 20.0]  # v, a, j
SNAP = 100.0
R_CYL = 0.8 + 0.25
CYL = [(3.0, 0.2), (5.5, -0.5), (7.5, 0.4)]
ELL_C, ELL_E = np.array([4.5, 1.5, 1.5]), np.array([1.0, 0.7, 0.7]) + 0.25
NX = 12 * N  # knot states
NV = NX + 3 * N  # plus snaps


def col(k, o, ax):
    """Column of derivative o (0 = p) on axis ax at knot k (1..N)."""
    return 12 * (k - 1) + 3 * o + ax


def scol(k, ax):
    return NX + 3 * k + ax


PHI = np.array([
    [1, DT, DT**2 / 2, DT**3 / 6],
    [0, 1, DT, DT**2 / 2],
    [0, 0, 1, DT],
    [0, 0, 0, 1],
])
GAM = np.array([DT**4 / 24, DT**3 / 6, DT**2 / 2, DT])


def fixed_rows(x0):
    """Dynamics, terminal rest and limit rows (those the obstacles do not change)."""
    ri, ci, vi, b = [], [], [], []
    r = 0
    for k in range(N):
        for o in range(4):
            for ax in range(3):
                ri.append(r); ci.append(col(k + 1, o, ax)); vi.append(1.0)
                rhs = 0.0
                for i in range(4):
                    if PHI[o, i] != 0.0:
                        if k == 0:
                            rhs += PHI[o, i] * x0[i][ax]
                        else:
                            ri.append(r); ci.append(col(k, i, ax)); vi.append(-PHI[o, i])
                ri.append(r); ci.append(scol(k, ax)); vi.append(-GAM[o])
                b.append(rhs)
                r += 1
    for o in range(1, 4):
        for ax in range(3):
            ri.append(r); ci.append(col(N, o, ax)); vi.append(1.0); b.append(0.0)
            r += 1
    n_eq = r
    for k in range(1, N + 1):
        for o in range(1, 4):
            for ax in range(3):
                for sg in (1.0, -1.0):
                    ri.append(r); ci.append(col(k, o, ax)); vi.append(sg); b.append(LIM[o - 1])
                    r += 1
    for k in range(N):
        for ax in range(3):
            for sg in (1.0, -1.0):
                ri.append(r); ci.append(scol(k, ax)); vi.append(sg); b.append(SNAP)
                r += 1
    return ri, ci, vi, b, n_eq


def cost():
    d = np.zeros(NV)
    q = np.zeros(NV)
    for k in range(1, N + 1):
        for ax in range(3):
            d[col(k, 0, ax)] = 2.0
            q[col(k, 0, ax)] = -2.0 * GOAL[ax]
    d[NX:] = 2e-3
    return sparse.diags(d).tocsc(), q


FIXED = None
UNSOLVED = []
# clarabel's linear solver: "auto" (its default) or "qdldl" (what squat's build uses).
METHOD = "auto"


def fixed():
    """The fixed rows (built once: only their right-hand side at step 0 moves)."""
    global FIXED
    if FIXED is None:
        zero = [np.zeros(3)] * 4
        fi, fc, fv, fb, n_eq = fixed_rows(zero)
        A = sparse.csr_matrix((fv, (fi, fc)), shape=(len(fb), NV))
        FIXED = (A, np.array(fb), n_eq) + cost()
    return FIXED


def cuts(ref):
    """Tangent half-spaces at the reference positions ref[k-1] (knots 1..N): n·p ≥ n·y
    at the projection y of the reference on each inflated obstacle, row (knot, obstacle)."""
    k = np.arange(1, N + 1)
    rows, cols, vals, b = [], [], [], []
    n_obs = len(CYL) + 1
    for i, (cx, cy) in enumerate(CYL):
        d = ref[:, :2] - np.array([cx, cy])
        n = d / np.maximum(np.linalg.norm(d, axis=1), 1e-9)[:, None]
        r = (k - 1) * n_obs + i
        for ax in range(2):
            rows.append(r); cols.append(12 * (k - 1) + ax); vals.append(-n[:, ax])
        b.append((r, -(n[:, 0] * cx + n[:, 1] * cy + R_CYL)))
    u = (ref - ELL_C) / ELL_E
    y = ELL_C + ELL_E * u / np.maximum(np.linalg.norm(u, axis=1), 1e-9)[:, None]
    n = (y - ELL_C) / ELL_E**2
    n /= np.linalg.norm(n, axis=1)[:, None]
    r = (k - 1) * n_obs + len(CYL)
    for ax in range(3):
        rows.append(r); cols.append(12 * (k - 1) + ax); vals.append(-n[:, ax])
    b.append((r, -(n * y).sum(axis=1)))
    m = N * n_obs
    bb = np.zeros(m)
    for r, v in b:
        bb[r] = v
    A = sparse.csr_matrix(
        (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(m, NV))
    return A, bb


def solve_scp(x0, ref, max_qps):
    A_fix, b_fix, n_eq, P, q = fixed()
    b_fix = b_fix.copy()
    for o in range(4):
        b_fix[3 * o:3 * o + 3] = sum(PHI[o, i] * x0[i] for i in range(4))
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    settings.direct_solve_method = METHOD
    qps = 0
    while True:
        A_cut, b_cut = cuts(ref)
        A = sparse.vstack([A_fix, A_cut]).tocsc()
        m = A.shape[0]
        cones = [clarabel.ZeroConeT(n_eq), clarabel.NonnegativeConeT(m - n_eq)]
        sol = clarabel.DefaultSolver(P, q, A, np.concatenate([b_fix, b_cut]), cones,
                                     settings).solve()
        qps += 1
        if str(sol.status) != "Solved":
            UNSOLVED.append(str(sol.status))
        x = np.array(sol.x)
        pos = x[:NX].reshape(N, 4, 3)[:, 0, :]
        moved = np.abs(pos - ref).max()
        ref = pos
        if moved < 1e-3 or qps >= max_qps:
            return x, pos, qps


def fly():
    x0 = [P0.copy(), np.zeros(3), np.zeros(3), np.zeros(3)]
    ref = np.array([P0 + (GOAL - P0) * (k / N) for k in range(1, N + 1)])
    times, path, replans = [], 0.0, 0
    while replans < 100 and np.linalg.norm(x0[0] - GOAL) > 0.1:
        t = time.perf_counter()
        x, pos, _ = solve_scp(x0, ref, 10 if replans == 0 else 5)
        if replans > 0:
            times.append(time.perf_counter() - t)
        else:
            UNSOLVED.clear()  # the cold plan's first QPs, linearised at a straight line
        replans += 1
        s0 = np.array([x[scol(0, ax)] for ax in range(3)])
        new = [sum(PHI[o, i] * x0[i] for i in range(4)) + GAM[o] * s0 for o in range(4)]
        path += np.linalg.norm(new[0] - x0[0])
        x0 = new
        ref = np.vstack([pos[1:], pos[-1:]])
    return replans, path, np.array(times) * 1e3


def main():
    global METHOD
    runs = int(sys.argv[1]) if len(sys.argv) > 1 else 3
    METHOD = sys.argv[2] if len(sys.argv) > 2 else "auto"
    for _ in range(runs):
        replans, path, ms = fly()
        print(f"replans {replans}, path {path:.2f} m, warm replan median {np.median(ms):.2f} ms, "
              f"p90 {np.percentile(ms, 90):.2f} ms, p99 {np.percentile(ms, 99):.2f} ms, "
              f"warm QPs not solved {len(UNSOLVED)}")


if __name__ == "__main__":
    main()
