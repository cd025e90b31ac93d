#!/usr/bin/env python3
"""Where a run's ATE comes from: stretch_errors.py RUN [--align FIRST:LAST] [FIRST:LAST ...]

For an nslslam run folder (trajectory.txt, tracking_frames.json, metrics.json naming a sequence
with groundtruth.txt, one row per frame): the se3 ATE over all frames, the se3 ATE over the frames
tracking did not lose (aligned on those alone, as metrics.json's ate.se3_tracked), and for each
stretch FIRST:LAST the RMS error of frames FIRST..LAST-1 under the all-frames alignment (or, with
--align, under the alignment of that stretch alone: the error after it measured from before it).
Needs numpy.
"""
import json
import sys

import numpy as np


def errors(P, G, on=None):
    on = slice(None) if on is None else on
    mu_p, mu_g = P[on].mean(0), G[on].mean(0)
    U, _, Vt = np.linalg.svd((P[on] - mu_p).T @ (G[on] - mu_g))
    D = np.eye(3)
    D[2, 2] = np.sign(np.linalg.det(Vt.T @ U.T))
    return np.linalg.norm(((Vt.T @ D @ U.T) @ (P - mu_p).T).T + mu_g - G, axis=1)


def rms(e):
    return 100 * np.sqrt((e**2).mean())


def main():
    if len(sys.argv) < 2:
        sys.exit(__doc__)
    run = sys.argv[1]
    P = np.loadtxt(run + "/trajectory.txt", ndmin=2)[:, 1:4]
    seq = json.load(open(run + "/metrics.json"))["sequence"]
    G = np.array([[float(x) for x in line.split()[1:4]] for line in open(seq + "/groundtruth.txt")
                  if line.strip() and not line.startswith("#")])[:len(P)]
    ok = np.array([f["status"] != "lost" for f in json.load(open(run + "/tracking_frames.json"))])
    args = sys.argv[2:]
    e = errors(P, G)
    out = [f"ATE se3 {rms(e):.2f} cm", f"tracked frames {rms(errors(P[ok], G[ok])):.2f} cm"]
    if args[:1] == ["--align"]:
        a, b = (int(x) for x in args[1].split(":"))
        e = errors(P, G, slice(a, b))
        out.append(f"aligned on frames {a}-{b - 1}")
        args = args[2:]
    for stretch in args:
        a, b = (int(x) for x in stretch.split(":"))
        out.append(f"frames {a}-{b - 1} {rms(e[a:b]):.2f} cm")
    print(f"{run}: " + ", ".join(out))


if __name__ == "__main__":
    main()
