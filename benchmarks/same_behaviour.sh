#!/usr/bin/env bash
# Does a change keep behaviour? Runs two nslslam binaries at one thread on the 8 procedural
# presets (848x480) with ground-truth and SGM depth, plus two runs against the synchronous
# (reproducible) optimised map, and compares their outputs byte for byte: trajectory.txt,
# gaussians.ply, reconstruction.ply, tracking_frames.json (without wall times) and metrics.json.
# Prints every difference and the largest relative difference of each differing metric; exits 1
# when anything differs.
# Usage: benchmarks/same_behaviour.sh BASE_BINARY NEW_BINARY [FRAMES] [WORK_DIR]
#   (defaults 120 frames and a temporary folder; sequences are synthesised with BASE_BINARY into
#   WORK_DIR/seq unless they exist, so the same WORK_DIR reuses them)
# MAP_PRESETS: the presets of the map runs (default room0 and office0 where PRESETS has them).
# Keys only the new binary writes (listed in NEW_KEYS, default "lost_reason kind") are ignored.
set -euo pipefail
BASE=${1:?base binary}
NEW=${2:?new binary}
FRAMES=${3:-120}
WORK=${4:-$(mktemp -d)}
NEW_KEYS=${NEW_KEYS:-lost_reason kind}
PRESETS=${PRESETS:-room0 room1 room2 office0 office1 office2 office3 office4}
# The synchronous optimised-map runs: room0 and office0 where PRESETS has them, else its first.
MAP_PRESETS=${MAP_PRESETS:-$(for p in $PRESETS; do case $p in room0|office0) echo "$p" ;; esac; done)}
MAP_PRESETS=${MAP_PRESETS:-${PRESETS%% *}}
mkdir -p "$WORK/seq"
for p in $PRESETS; do
  [ -f "$WORK/seq/$p/sequence.yaml" ] || "$BASE" --threads 1 --log-level warn synth --preset "$p" \
    --frames "$FRAMES" --size 848x480 --out "$WORK/seq/$p" > /dev/null
done
run_all() {  # binary tag
  for p in $PRESETS; do
    for d in gt sgm; do
      "$1" --threads 1 --log-level warn run --sequence "$WORK/seq/$p" --depth "$d" \
        --out "$WORK/$2/$d/$p" > /dev/null
    done
  done
  for p in $MAP_PRESETS; do
    "$1" --threads 1 --log-level warn run --sequence "$WORK/seq/$p" --depth gt --frames 60 \
      --set mapping.enabled=true --set mapping.mapper.async=false --out "$WORK/$2/map/$p" > /dev/null
  done
}
run_all "$BASE" base
run_all "$NEW" new
PRESETS_RUN="$PRESETS $MAP_PRESETS" python3 - "$WORK" "$NEW_KEYS" <<'PY'
import filecmp, json, os, sys
work, new_keys = sys.argv[1], sys.argv[2].split()
def strip(x):
    if isinstance(x, dict):
        return {k: strip(v) for k, v in x.items() if k not in new_keys and k != "ms"}
    if isinstance(x, list):
        return [strip(v) for v in x]
    return x
def diffs(a, b, path=""):
    if isinstance(a, dict) and isinstance(b, dict):
        for k in sorted(set(a) | set(b)):
            yield from diffs(a.get(k), b.get(k), f"{path}.{k}")
    elif isinstance(a, list) and isinstance(b, list) and len(a) == len(b):
        for i, (x, y) in enumerate(zip(a, b)):
            yield from diffs(x, y, f"{path}[{i}]")
    elif a != b:
        yield path, a, b
bad = 0
for kind in ("gt", "sgm", "map"):
    root = os.path.join(work, "base", kind)
    # Only this run's presets: a reused WORK_DIR may hold others from earlier runs.
    wanted = set(os.environ.get("PRESETS_RUN", "").split())
    for p in sorted(os.listdir(root)):
        if wanted and p not in wanted:
            continue
        a, b = os.path.join(root, p), os.path.join(work, "new", kind, p)
        for f in ("trajectory.txt", "gaussians.ply", "reconstruction.ply"):
            if not filecmp.cmp(os.path.join(a, f), os.path.join(b, f), shallow=False):
                print(f"DIFF {kind}/{p}/{f}"); bad = 1
        for f in ("tracking_frames.json", "metrics.json"):
            if not os.path.exists(os.path.join(a, f)):
                continue
            ja = strip(json.load(open(os.path.join(a, f))))
            jb = strip(json.load(open(os.path.join(b, f))))
            for where, x, y in diffs(ja, jb):
                rel = (abs(x - y) / max(abs(x), 1e-300)
                       if isinstance(x, (int, float)) and isinstance(y, (int, float)) else None)
                print(f"DIFF {kind}/{p}/{f}{where}: {x} -> {y}" + (f" (rel {rel:.2e})" if rel is not None else ""))
                bad = 1
print("identical" if not bad else "differences above")
sys.exit(bad)
PY
