#!/usr/bin/env python3
"""Makes a perturbed copy of an nslslam-sl sequence to test tracking loss and recovery.

  perturb_sequence.py SRC DST --blackout A:B   frames A..B-1 see nothing: every per-frame image
                                               (IR, colour, depth) is all zero; poses stay
  perturb_sequence.py SRC DST --drop A:B       frames A..B-1 are removed: the camera jumps from
                                               frame A-1 to frame B between two frames

Unchanged files are hard-linked (or copied across file systems). Timestamps are kept: a dropped
stretch leaves a gap in timestamps.txt, and groundtruth.txt keeps the remaining frames' rows, so
ATE is scored against the same ground truth. Only the standard library is used (PNG via zlib).
"""
import argparse
import os
import re
import shutil
import struct
import sys
import zlib

FRAME_FILE = re.compile(r"^(\d{6})\.(png|pfm|jpg)$")


def fail(msg):
    print(f"perturb_sequence: {msg}", file=sys.stderr)
    sys.exit(2)


def link_or_copy(src, dst):
    try:
        os.link(src, dst)
    except OSError:
        shutil.copy2(src, dst)


def png_chunk(kind, data):
    crc = zlib.crc32(kind + data) & 0xFFFFFFFF
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", crc)


def write_black_png(src, dst):
    """An all-zero PNG with the size, bit depth and colour type of src."""
    with open(src, "rb") as f:
        head = f.read(33)
    if len(head) < 33 or head[:8] != b"\x89PNG\r\n\x1a\n" or head[12:16] != b"IHDR":
        fail(f"{src}: not a PNG")
    width, height, depth, colour = struct.unpack(">IIBB", head[16:26])
    channels = {0: 1, 2: 3, 4: 2, 6: 4}.get(colour)
    if channels is None or depth not in (8, 16):
        fail(f"{src}: PNG colour type {colour} / bit depth {depth} not handled")
    row = b"\x00" * (1 + width * channels * depth // 8)  # filter byte 0, then zeros
    data = zlib.compress(row * height, 9)
    ihdr = struct.pack(">IIBBBBB", width, height, depth, colour, 0, 0, 0)
    with open(dst, "wb") as f:
        f.write(b"\x89PNG\r\n\x1a\n" + png_chunk(b"IHDR", ihdr) + png_chunk(b"IDAT", data) +
                png_chunk(b"IEND", b""))


def read_timestamps(src, n, fps):
    path = os.path.join(src, "timestamps.txt")
    if not os.path.exists(path):
        return [i / fps for i in range(n)]
    out = []
    with open(path) as f:
        for line in f:
            s = line.strip()
            if s and not s.startswith("#"):
                out.append(float(s))
    if len(out) != n:
        fail(f"{path}: {len(out)} timestamps for {n} frames")
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("src")
    ap.add_argument("dst")
    g = ap.add_mutually_exclusive_group(required=True)
    g.add_argument("--blackout", metavar="A:B")
    g.add_argument("--drop", metavar="A:B")
    args = ap.parse_args()

    yaml_path = os.path.join(args.src, "sequence.yaml")
    if not os.path.exists(yaml_path):
        fail(f"{yaml_path}: missing (an nslslam-sl sequence is needed)")
    with open(yaml_path) as f:
        yaml_text = f.read()
    m = re.search(r"^num_frames:\s*(\d+)\s*$", yaml_text, re.M)
    fm = re.search(r"^fps:\s*([0-9.eE+-]+)\s*$", yaml_text, re.M)
    if not m or not fm:
        fail(f"{yaml_path}: num_frames or fps not found")
    n, fps = int(m.group(1)), float(fm.group(1))
    a, b = (int(v) for v in (args.blackout or args.drop).split(":"))
    if not 0 < a < b < n:
        fail(f"range {a}:{b} must satisfy 0 < A < B < num_frames ({n})")
    if os.path.exists(args.dst):
        fail(f"{args.dst}: exists")
    os.makedirs(args.dst)

    keep = [i for i in range(n) if args.blackout or not a <= i < b]
    new_index = {old: new for new, old in enumerate(keep)}
    stamps = read_timestamps(args.src, n, fps)

    for entry in sorted(os.listdir(args.src)):
        s = os.path.join(args.src, entry)
        d = os.path.join(args.dst, entry)
        if entry in ("sequence.yaml", "timestamps.txt", "groundtruth.txt"):
            continue
        if not os.path.isdir(s):
            link_or_copy(s, d)
            continue
        os.makedirs(d)
        for name in sorted(os.listdir(s)):
            fmatch = FRAME_FILE.match(name)
            if not fmatch:
                link_or_copy(os.path.join(s, name), os.path.join(d, name))
                continue
            i = int(fmatch.group(1))
            if i not in new_index:
                continue
            out = os.path.join(d, f"{new_index[i]:06d}.{fmatch.group(2)}")
            if args.blackout and a <= i < b:
                if fmatch.group(2) != "png":
                    fail(f"{os.path.join(s, name)}: only PNG frames can be blacked out")
                write_black_png(os.path.join(s, name), out)
            else:
                link_or_copy(os.path.join(s, name), out)

    with open(os.path.join(args.dst, "sequence.yaml"), "w") as f:
        f.write(re.sub(r"^num_frames:.*$", f"num_frames: {len(keep)}", yaml_text, flags=re.M))
    with open(os.path.join(args.dst, "timestamps.txt"), "w") as f:
        f.write("# nslslam sequence: per-frame timestamps, frame 0 first\n")
        f.write("# timestamp (s), one line per frame\n")
        for i in keep:
            f.write(f"{stamps[i]!r}\n")
    gt = os.path.join(args.src, "groundtruth.txt")
    if os.path.exists(gt):
        kept = {round(stamps[i], 6) for i in keep}
        with open(gt) as fin, open(os.path.join(args.dst, "groundtruth.txt"), "w") as fout:
            for line in fin:
                s = line.strip()
                if not s or s.startswith("#") or round(float(s.split()[0]), 6) in kept:
                    fout.write(line)


if __name__ == "__main__":
    main()
