#!/usr/bin/env python3
"""ATE se3 of a run on a 7-Scenes folder against its reference, as shipped and with one step of
the reference repaired.

  reference_step.py SEQ RUN K

`eval consistency` flags reference steps: a frame pair K-1, K where the reference's relative
pose disagrees with the depth far more than the estimate's (7-Scenes redkitchen: K = 122). Here
the reference's motion K-1 -> K is replaced by the mean of its neighbours' (K-2 -> K-1 and
K -> K+1, averaged in the Lie algebra) and every later reference pose moves with it; both ATEs
(se3 Umeyama over all frames of RUN/trajectory.txt, row i = frame i) and the size of the step
are printed. Needs numpy.
"""
import sys

import numpy as np


def log_so3(R):
    th = np.arccos(np.clip((np.trace(R) - 1) / 2, -1, 1))
    w = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    return w * (0.5 if th < 1e-9 else th / (2 * np.sin(th)))


def exp_so3(w):
    th = np.linalg.norm(w)
    W = np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])
    if th < 1e-12:
        return np.eye(3) + W
    return np.eye(3) + np.sin(th) / th * W + (1 - np.cos(th)) / th**2 * W @ W


def ate_se3(gt, est):
    mu_e, mu_g = est.mean(0), gt.mean(0)
    U, _, Vt = np.linalg.svd((est - mu_e).T @ (gt - mu_g))
    D = np.eye(3)
    D[2, 2] = np.sign(np.linalg.det(Vt.T @ U.T))
    R = Vt.T @ D @ U.T
    e = np.linalg.norm((R @ (est - mu_e).T).T + mu_g - gt, axis=1)
    return np.sqrt((e**2).mean())


def main():
    if len(sys.argv) != 4:
        sys.exit(__doc__)
    seq, run, k = sys.argv[1], sys.argv[2], int(sys.argv[3])
    est = np.loadtxt(run + "/trajectory.txt", ndmin=2)[:, 1:4]
    n = len(est)
    if not 2 <= k < n - 1:
        sys.exit(f"reference_step: K must be in [2, {n - 2}] for a run of {n} frames")
    G = [np.loadtxt(f"{seq}/frame-{i:06d}.pose.txt") for i in range(n)]
    rel = lambda a, b: np.linalg.inv(G[a]) @ G[b]
    A, B = rel(k - 2, k - 1), rel(k, k + 1)
    M = np.eye(4)
    M[:3, :3] = exp_so3(0.5 * (log_so3(A[:3, :3]) + log_so3(B[:3, :3])))
    M[:3, 3] = 0.5 * (A[:3, 3] + B[:3, 3])
    fix = G[k - 1] @ M @ np.linalg.inv(G[k])
    H = [g if i < k else fix @ g for i, g in enumerate(G)]
    raw = ate_se3(np.array([g[:3, 3] for g in G]), est)
    repaired = ate_se3(np.array([h[:3, 3] for h in H]), est)
    step = G[k - 1] @ M
    print(f"ATE se3 {100 * raw:.3f} cm as shipped, {100 * repaired:.3f} cm with the reference's "
          f"step at frame {k} repaired (the step: "
          f"{1000 * np.linalg.norm(G[k][:3, 3] - step[:3, 3]):.1f} mm)")


if __name__ == "__main__":
    main()
