#!/usr/bin/env python3
"""How well LOST poses can be bridged: simulated 30-frame gaps in finished runs.

  bridge_strategies.py nsl|7scenes RUN...

For each run (an nslslam run folder: trajectory.txt, metrics.json naming its sequence; for
7scenes the 7-Scenes folder of ../shared/data/real/7scenes_1000) the estimate is se3-aligned to
the ground truth once; then a gap of 30 frames is cut at every 7th frame from 20 on, its positions
are rebuilt from the estimated poses around it by each strategy, and the RMS distance to the
ground truth over the gap is averaged over the gaps. Strategies: `lin` (a straight line), `cub3K`
(the cubic with the mean velocities over K frames on either side; the pipeline's bridge is
cub33), `cubqK` (the cubic with velocities from a quadratic fit over K frames), `quinK` (the
quintic with velocities and accelerations from that fit). Positions only: ATE reads no rotation.
Needs numpy.
"""
import json
import sys

import numpy as np

GAP = 30
STRATEGIES = ["lin", "cub31", "cub33", "cub35", "cubq5", "cubq8", "cubq12", "quin5", "quin8",
              "quin12"]


def aligned(P, G):
    mu_p, mu_g = P.mean(0), G.mean(0)
    U, _, Vt = np.linalg.svd((P - mu_p).T @ (G - mu_g))
    D = np.eye(3)
    D[2, 2] = np.sign(np.linalg.det(Vt.T @ U.T))
    return ((Vt.T @ D @ U.T) @ (P - mu_p).T).T + mu_g


def load(kind, run):
    P = np.loadtxt(run + "/trajectory.txt", ndmin=2)[:, 1:4]
    if kind == "7scenes":
        seq = "../shared/data/real/7scenes_1000"
        G = np.array([np.loadtxt(f"{seq}/frame-{i:06d}.pose.txt")[:3, 3] for i in range(len(P))])
    else:
        seq = json.load(open(run + "/metrics.json"))["sequence"]
        G = np.array([[float(x) for x in line.split()[1:4]] for line in open(seq + "/groundtruth.txt")
                      if line.strip() and not line.startswith("#")])[:len(P)]
    return P, G


def derivatives(P, frames, at):
    t = np.array(frames, float) - at
    c = np.linalg.lstsq(np.vander(t, 3, increasing=True), P[frames], rcond=None)[0]
    return c[1], 2 * c[2]


def cubic(p0, v0, p1, v1, T, s):
    return ((2 * s**3 - 3 * s**2 + 1) * p0 + (s**3 - 2 * s**2 + s) * T * v0 +
            (-2 * s**3 + 3 * s**2) * p1 + (s**3 - s**2) * T * v1)


def quintic(p0, v0, a0, p1, v1, a1, T, s):
    h = [1 - 10 * s**3 + 15 * s**4 - 6 * s**5, s - 6 * s**3 + 8 * s**4 - 3 * s**5,
         0.5 * s**2 - 1.5 * s**3 + 1.5 * s**4 - 0.5 * s**5, 10 * s**3 - 15 * s**4 + 6 * s**5,
         -4 * s**3 + 7 * s**4 - 3 * s**5, 0.5 * s**3 - s**4 + 0.5 * s**5]
    return (h[0] * p0 + h[1] * T * v0 + h[2] * T * T * a0 + h[3] * p1 + h[4] * T * v1 +
            h[5] * T * T * a1)


def bridge(P, b, e, how):
    """Positions of frames b..e-1 from the frames before b and from e on (time in frames)."""
    T = e - (b - 1)
    out = []
    for k in range(b, e):
        s = (k - (b - 1)) / T
        if how == "lin":
            out.append(P[b - 1] + s * (P[e] - P[b - 1]))
            continue
        kind, K = how[:4], int(how[4:])  # cub3 / cubq / quin, then the frames K
        if kind == "cub3":
            v0, v1 = (P[b - 1] - P[b - 1 - K]) / K, (P[e + K] - P[e]) / K
            out.append(cubic(P[b - 1], v0, P[e], v1, T, s))
            continue
        v0, a0 = derivatives(P, list(range(b - K, b)), b - 1)
        v1, a1 = derivatives(P, list(range(e, e + K)), e)
        out.append(cubic(P[b - 1], v0, P[e], v1, T, s) if kind == "cubq" else
                   quintic(P[b - 1], v0, a0, P[e], v1, a1, T, s))
    return np.array(out)


def main():
    if len(sys.argv) < 3 or sys.argv[1] not in ("nsl", "7scenes"):
        sys.exit(__doc__)
    kind, runs = sys.argv[1], sys.argv[2:]
    totals = {h: [] for h in STRATEGIES}
    for run in runs:
        P, G = load(kind, run)
        A = aligned(P, G)
        row = []
        for h in STRATEGIES:
            errors = [np.sqrt((np.linalg.norm(bridge(A, b, b + GAP, h) - G[b:b + GAP], axis=1)**2)
                              .mean()) for b in range(20, len(A) - GAP - 20, 7)]
            totals[h].append(np.mean(errors))
            row.append(f"{h} {100 * totals[h][-1]:.2f}")
        print(run, " ".join(row))
    print("mean (cm)", " ".join(f"{h} {100 * np.mean(v):.2f}" for h, v in totals.items()))


if __name__ == "__main__":
    main()
