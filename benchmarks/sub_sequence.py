#!/usr/bin/env python3
"""Makes a sub-sequence of an nslslam-sl sequence: frames FIRST..FIRST+COUNT-1, renumbered from 0.

  sub_sequence.py SRC DST FIRST COUNT

Frame files are symbolic links into SRC; sequence.yaml gets num_frames COUNT; groundtruth.txt
keeps the rows of those frames, re-timed to (i - FIRST) / fps like the renumbered frames. Other
files (pattern, scene) are linked. For sequences without timestamps.txt (the synthesised ones).
Only the standard library is used.
"""
import os
import re
import sys


def fail(msg):
    print(f"sub_sequence: {msg}", file=sys.stderr)
    sys.exit(2)


def main():
    if len(sys.argv) != 5:
        fail("usage: sub_sequence.py SRC DST FIRST COUNT")
    src, dst = sys.argv[1], sys.argv[2]
    first, count = int(sys.argv[3]), int(sys.argv[4])
    yaml_path = os.path.join(src, "sequence.yaml")
    if not os.path.isfile(yaml_path):
        fail(f"{yaml_path}: no such file")
    if os.path.exists(os.path.join(src, "timestamps.txt")):
        fail(f"{src}: has timestamps.txt (not supported)")
    text = open(yaml_path).read()
    n = re.search(r"^num_frames: (\d+)", text, re.M)
    fps = re.search(r"^fps: ([0-9.eE+-]+)", text, re.M)
    if not n or not fps:
        fail(f"{yaml_path}: no num_frames or fps")
    if first < 0 or count < 1 or first + count > int(n.group(1)):
        fail(f"frames {first}..{first + count - 1} are not inside 0..{int(n.group(1)) - 1}")
    if os.path.exists(dst):
        fail(f"{dst}: exists")
    os.makedirs(dst)
    rate = float(fps.group(1))
    frame_file = re.compile(r"^(\d{6})\.(\w+)$")
    for name in sorted(os.listdir(src)):
        path = os.path.abspath(os.path.join(src, name))
        if os.path.isdir(path):
            os.makedirs(os.path.join(dst, name))
            for f in sorted(os.listdir(path)):
                m = frame_file.match(f)
                if m and first <= int(m.group(1)) < first + count:
                    new = "%06d.%s" % (int(m.group(1)) - first, m.group(2))
                    os.symlink(os.path.join(path, f), os.path.join(dst, name, new))
        elif name == "sequence.yaml":
            out = re.sub(r"^num_frames: \d+", f"num_frames: {count}", text, flags=re.M)
            open(os.path.join(dst, name), "w").write(out)
        elif name == "groundtruth.txt":
            rows = []
            for line in open(path):
                if line.startswith("#") or not line.strip():
                    rows.append(line)
                    continue
                v = line.split()
                i = round(float(v[0]) * rate)
                if first <= i < first + count:
                    rows.append("%.6f %s\n" % ((i - first) / rate, " ".join(v[1:])))
            open(os.path.join(dst, name), "w").writelines(rows)
        else:
            os.symlink(path, os.path.join(dst, name))


if __name__ == "__main__":
    main()
