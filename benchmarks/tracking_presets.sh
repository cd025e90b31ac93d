#!/usr/bin/env bash
# Whole-sequence tracking benchmark: `nslslam run --depth DEPTH` on the 8 procedural presets at
# 848x480, anchors on and off. Writes benchmarks/results/tracking_presets[_DEPTH][_TAG].json and
# prints a table.
# Usage: benchmarks/tracking_presets.sh [FRAMES] [THREADS] [SEQ_CACHE_DIR]   (defaults 300, 2, tmp)
# Environment: DEPTH=gt|sgm (default gt), ANCHORS="true false" (modes to run), PRESETS="room0 ..."
# (default all 8), EXTRA="--set key=value ..." (more run options), TAG=name (suffix of the JSON),
# RUN_DIR=dir (keep the run outputs there; default a temporary folder), NSL=binary (default
# build/bin/nslslam), SYNTH_EXTRA="--realism handheld" (more synth options; give the tier its own
# SEQ_CACHE_DIR).
# Sequences are synthesised into SEQ_CACHE_DIR/<preset> unless they already exist there.
set -euo pipefail
cd "$(dirname "$0")/.."
FRAMES=${1:-300}
THREADS=${2:-2}
CACHE=${3:-$(mktemp -d)}
mkdir -p "$CACHE"
NSL=${NSL:-build/bin/nslslam}
DEPTH=${DEPTH:-gt}
ANCHORS=${ANCHORS:-true false}
PRESETS=${PRESETS:-room0 room1 room2 office0 office1 office2 office3 office4}
EXTRA=${EXTRA:-}
SYNTH_EXTRA=${SYNTH_EXTRA:-}
RESULT=benchmarks/results/tracking_presets$([ "$DEPTH" = gt ] || echo "_$DEPTH")${TAG:+_$TAG}.json
if [ -n "${RUN_DIR:-}" ]; then OUT=$RUN_DIR; mkdir -p "$OUT"; else OUT=$(mktemp -d); trap 'rm -rf "$OUT"' EXIT; fi
rows=()
for p in $PRESETS; do
  if [ ! -f "$CACHE/$p/sequence.yaml" ]; then
    "$NSL" --threads "$THREADS" --log-level warn synth --preset "$p" --frames "$FRAMES" \
      --size 848x480 $SYNTH_EXTRA --out "$CACHE/$p" > "$CACHE/$p.json"
  fi
  for anchors in $ANCHORS; do
    "$NSL" --threads "$THREADS" --log-level warn run --sequence "$CACHE/$p" --depth "$DEPTH" \
      --out "$OUT/$p-$anchors" --frames "$FRAMES" --set tracking.anchors=$anchors $EXTRA > /dev/null
    row=$(python3 - "$OUT/$p-$anchors" "$p" "$anchors" "$CACHE/$p.json" <<'PY'
import json, sys
d, p, a, synth = sys.argv[1], sys.argv[2], sys.argv[3] == 'true', sys.argv[4]
m = json.load(open(d + '/metrics.json')); t = json.load(open(d + '/timings.json'))
fr = json.load(open(d + '/tracking_frames.json'))
seg = json.load(open(synth)).get('plane_segment', [-1, -1])
def tum(path):  # rows of tx ty tz qx qy qz qw
    rows = []
    for line in open(path):
        if line.startswith('#') or not line.strip(): continue
        rows.append([float(x) for x in line.split()[1:8]])
    return rows
ref = tum(m['sequence'] + '/groundtruth.txt')
def err(i): return sum((a - b) ** 2 for a, b in zip(ref[i][0:3], fr[i]['t'])) ** 0.5
seg_err = [err(i) for i in range(max(seg[0], 0), min(seg[1], len(fr)))] if seg[0] >= 0 else []
# Drift within the segment: each frame position relative to the first frame of the segment, in the
# camera axes of that frame, against the same from the ground truth (what the segment itself adds,
# without the error inherited from before it).
def rot(q):
    x, y, z, w = q
    return [[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]]
def rel(rows, s, i):
    R = rot(rows[s][3:7]); d = [rows[i][k] - rows[s][k] for k in range(3)]
    return [sum(R[r][c] * d[r] for r in range(3)) for c in range(3)]
seg_drift = []
if seg_err:
    est = tum(d + '/trajectory.txt')
    s0 = seg[0]
    if len(est) == len(fr) and len(ref) >= len(fr):
        seg_drift = [sum((a - b) ** 2 for a, b in zip(rel(est, s0, i), rel(ref, s0, i))) ** 0.5
                     for i in range(s0, min(seg[1], len(fr)))]
print(json.dumps({'preset': p, 'anchors': a, 'frames': m['frames'],
  'ate_first_frame_rmse': m['ate']['first_frame']['rmse'], 'ate_se3_rmse': m['ate']['se3']['rmse'],
  'fscore': m['reconstruction']['fscore'],
  'retracked_frames': m['tracking'].get('retracked_frames'),
  'max_applied_correction_m': m['tracking'].get('max_applied_correction_m'),
  'rpe_trans_rmse': m.get('rpe', {}).get('trans_rmse'), 'rpe_rot_rmse_deg': m.get('rpe', {}).get('rot_rmse_deg'), 'precision': m['reconstruction']['precision'],
  'recall': m['reconstruction']['recall'],
  'fscore_observed': m.get('reconstruction_observed', {}).get('fscore'), 'lost_frames': m['tracking']['lost_frames'],
  'keyframes': m['tracking']['keyframes'], 'mean_anchor_count': m['tracking']['mean_anchor_count'],
  'plane_segment': seg, 'plane_segment_mean_error': sum(seg_err) / len(seg_err) if seg_err else None,
  'plane_segment_drift': sum(seg_drift) / len(seg_drift) if seg_drift else None,
  'degenerate_frames': sum(1 for f in fr if f.get('degenerate_directions', 0) > 0),
  'weak_frames': m['tracking'].get('weak_frames'),
  'plane_segment_weak_frames': sum(1 for f in fr[max(seg[0], 0):max(seg[1], 0)] if f.get('weak_view')),
  'plane_segment_degenerate_frames': sum(1 for f in fr[max(seg[0], 0):max(seg[1], 0)]
                                         if f.get('degenerate_directions', 0) > 0),
  'plane_segment_mean_anchor_count': (sum(f.get('anchor_count', 0) for f in fr[seg[0]:seg[1]]) /
                                      max(1, len(fr[seg[0]:seg[1]]))) if seg[0] >= 0 else None,
  'tracking_fps': t['tracking_fps'], 'tracking_ms_per_frame': t['tracking_ms_per_frame']}))
PY
)
    echo "$row"
    rows+=("$row")
  done
done
mkdir -p benchmarks/results
printf '%s\n' "${rows[@]}" | python3 -c "
import json, sys, datetime
rows = [json.loads(l) for l in sys.stdin if l.strip()]
print(json.dumps({'benchmark': 'tracking_presets', 'size': '848x480', 'depth': '$DEPTH', 'extra': '$EXTRA',
  'synth_extra': '$SYNTH_EXTRA',
  'threads': $THREADS, 'frames': $FRAMES, 'date': datetime.date.today().isoformat(), 'rows': rows}, indent=2))
" > "$RESULT"
python3 - "$RESULT" <<'PY'
import json
import sys
d = json.load(open(sys.argv[1]))
for a in (True, False):
    r = [x for x in d['rows'] if x['anchors'] == a]
    n = len(r)
    if n == 0: continue
    print(f"anchors {'on ' if a else 'off'}: mean ATE first-frame {sum(x['ate_first_frame_rmse'] for x in r)/n:.4f} m, "
          f"se3 {sum(x['ate_se3_rmse'] for x in r)/n:.4f} m, F {sum(x['fscore'] for x in r)/n:.3f}, "
          f"precision {sum(x['precision'] for x in r)/n:.3f}, tracking {sum(x['tracking_fps'] for x in r)/n:.1f} frames/s")
PY
