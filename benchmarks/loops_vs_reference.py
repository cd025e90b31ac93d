#!/usr/bin/env python3
"""Loop closures of a 7-Scenes run against the dataset's reference poses, and which of the two the
depth supports. Needs numpy (Debian python3-numpy).

  build/bin/nslslam --log-level debug run --sequence SEQ --depth sensor ... --out OUT 2> OUT.log
  python3 benchmarks/loops_vs_reference.py SEQ OUT.log [--fit A,B ...] [--run OUT]

For every accepted loop (the backend's debug line "backend: loop A B tx ty tz qx qy qz qw"): the
error of its relative pose old_from_cur against the reference's, and the GICP overlap. With
--fit A,B: both keyframes' depth clouds (every 4th pixel) are aligned once with the reference's
relative pose and once with the loop's, and with poses interpolated between them (t = 0 is the
reference, t = 1 the loop): the fraction of points of B within 1 / 2 / 3 cm of A. With --run: the
run's end-to-start drift (the error of the relative pose between its first and last frame).
"""
import argparse
import re
import struct
import zlib

import numpy as np


def quat_to_rot(x, y, z, w):
    n = np.sqrt(x * x + y * y + z * z + w * w)
    x, y, z, w = x / n, y / n, z / n, w / n
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def read_png16(path):
    """A 16-bit greyscale PNG (7-Scenes depth) without an image library."""
    data = open(path, 'rb').read()
    assert data[:8] == b'\x89PNG\r\n\x1a\n', path
    pos, idat, w, h = 8, b'', 0, 0
    while pos < len(data):
        n = struct.unpack('>I', data[pos:pos + 4])[0]
        kind, body = data[pos + 4:pos + 8], data[pos + 8:pos + 8 + n]
        pos += 12 + n
        if kind == b'IHDR':
            w, h, depth, colour = struct.unpack('>IIBB', body[:10])
            assert depth == 16 and colour == 0, path
        elif kind == b'IDAT':
            idat += body
    raw = zlib.decompress(idat)
    stride = 2 * w
    out = np.zeros((h, stride), np.int32)
    prev = np.zeros(stride, np.int32)
    for y in range(h):
        f = raw[y * (stride + 1)]
        line = np.frombuffer(raw[y * (stride + 1) + 1:(y + 1) * (stride + 1)], np.uint8).astype(np.int32)
        cur = line.copy()
        if f == 2:
            cur = (line + prev) & 255
        elif f in (1, 3, 4):
            for i in range(stride):
                a = cur[i - 2] if i >= 2 else 0
                b, c = prev[i], (prev[i - 2] if i >= 2 else 0)
                if f == 1:
                    p = a
                elif f == 3:
                    p = (a + b) // 2
                else:
                    e = a + b - c
                    pa, pb, pc = abs(e - a), abs(e - b), abs(e - c)
                    p = a if pa <= pb and pa <= pc else (b if pb <= pc else c)
                cur[i] = (line[i] + p) & 255
        out[y] = cur
        prev = cur
    return out.astype(np.uint8).view('>u2').astype(np.float64).reshape(h, w)


def depth_cloud(seq, frame, step=4):
    d = read_png16(f'{seq}/frame-{frame:06d}.depth.png') / 1000.0
    ys, xs = np.mgrid[0:d.shape[0]:step, 0:d.shape[1]:step]
    z = d[ys, xs]
    m = (z > 0.2) & (z < 4.0)
    return np.stack([(xs[m] - 320) * z[m] / 585, (ys[m] - 240) * z[m] / 585, z[m]], 1)


def reference(seq, frame):
    return np.loadtxt(f'{seq}/frame-{frame:06d}.pose.txt')


def angle_deg(r):
    return np.degrees(np.arccos(np.clip((np.trace(r) - 1) / 2, -1, 1)))


def interpolate(a, b, t):
    """Pose t of the way from a to b (translation linearly, rotation along the geodesic)."""
    r = a[:3, :3].T @ b[:3, :3]
    ang = np.radians(angle_deg(r))
    rt = np.eye(3)
    if ang > 1e-9:
        w = np.array([r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1]]) / (2 * np.sin(ang))
        k = np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])
        rt = np.eye(3) + np.sin(ang * t) * k + (1 - np.cos(ang * t)) * k @ k
    out = np.eye(4)
    out[:3, :3] = a[:3, :3] @ rt
    out[:3, 3] = (1 - t) * a[:3, 3] + t * b[:3, 3]
    return out


def nearest(points, target, chunk=2000):
    d = []
    for i in range(0, len(points), chunk):
        p = points[i:i + chunk]
        d.append(np.sqrt(((p[:, None, :] - target[None, :, :]) ** 2).sum(-1).min(1)))
    return np.concatenate(d)


def read_tum(path):
    poses = []
    for line in open(path):
        if line.startswith('#') or not line.strip():
            continue
        v = [float(x) for x in line.split()]
        t = np.eye(4)
        t[:3, :3] = quat_to_rot(*v[4:8])
        t[:3, 3] = v[1:4]
        poses.append(t)
    return poses


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument('sequence')
    ap.add_argument('log')
    ap.add_argument('--fit', nargs='*', default=[])
    ap.add_argument('--run')
    a = ap.parse_args()
    overlap, loops = {}, {}
    for line in open(a.log):
        m = re.search(r'loop refinement (\d+) (\d+) weakest \S+ overlap (\S+)', line)
        if m:
            overlap[(int(m[1]), int(m[2]))] = float(m[3])
        m = re.search(r'backend: loop (\d+) (\d+) ((?:\S+ ){7})change', line)
        if m:
            v = [float(x) for x in m[3].split()]
            z = np.eye(4)
            z[:3, :3] = quat_to_rot(*v[3:7])
            z[:3, 3] = v[0:3]
            loops[(int(m[1]), int(m[2]))] = z
    errors = []
    for (i, j), z in loops.items():
        ref = np.linalg.inv(reference(a.sequence, i)) @ reference(a.sequence, j)
        e = np.linalg.inv(ref) @ z
        errors.append(np.linalg.norm(e[:3, 3]))
        print(f'loop {i:5d} {j:5d}: against the reference {errors[-1] * 100:5.2f} cm '
              f'{angle_deg(e[:3, :3]):5.2f} deg, keyframes {np.linalg.norm(ref[:3, 3]):.2f} m apart, '
              f'overlap {overlap.get((i, j), float("nan")):.2f}')
    if errors:
        e = np.array(errors)
        print(f'{len(e)} loops: median {np.median(e) * 100:.2f} cm, mean {e.mean() * 100:.2f} cm, '
              f'{(e > 0.04).sum()} above 4 cm')
    for pair in a.fit:
        i, j = (int(x) for x in pair.split(','))
        pa, pb = depth_cloud(a.sequence, i), depth_cloud(a.sequence, j)
        ref = np.linalg.inv(reference(a.sequence, i)) @ reference(a.sequence, j)
        z = loops[(i, j)]
        for t in (-0.25, 0.0, 0.25, 0.5, 0.75, 1.0, 1.25):
            p = interpolate(ref, z, t)
            d = nearest(pb @ p[:3, :3].T + p[:3, 3], pa)
            print(f'fit {i},{j} t {t:5.2f}: within 1 cm {(d < 0.01).mean():.3f}, '
                  f'2 cm {(d < 0.02).mean():.3f}, 3 cm {(d < 0.03).mean():.3f}')
    if a.run:
        est = read_tum(f'{a.run}/trajectory.txt')
        n = len(est)
        ref = np.linalg.inv(reference(a.sequence, 0)) @ reference(a.sequence, n - 1)
        e = np.linalg.inv(ref) @ (np.linalg.inv(est[0]) @ est[n - 1])
        print(f'end-to-start drift (frames 0 and {n - 1}): {np.linalg.norm(e[:3, 3]) * 100:.2f} cm')


if __name__ == '__main__':
    main()
