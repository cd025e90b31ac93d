#!/usr/bin/env bash
# Real-data benchmark: every real sequence with ground truth under SHARED/real (today 7-Scenes
# redkitchen, 1000 Kinect v1 frames, in the dataset's own layout; TUM RGB-D folders are picked up
# the same way), run with the sensor's own depth, anchors on and off: ATE (se3, first frame), RPE
# (1 s), LOST, weak and re-tracked frames, the largest correction applied to a prediction. Then,
# unless PRESETS_TOO=0, the 8 presets in the hand-held realism tier with SGM depth (through
# tracking_presets.sh, SYNTH_EXTRA="--realism handheld").
# Writes benchmarks/results/real_data.json and prints a table.
# Usage: benchmarks/real_data.sh [SHARED_DIR] [THREADS] [PRESET_FRAMES] [SEQ_CACHE_DIR]
#   (defaults ../shared/data, 2, 300, a temporary folder)
# Environment: ANCHORS="true false", EXTRA="--set key=value ..." (more run options), NSL=binary,
# RUN_DIR=dir (keep run outputs), PRESETS_TOO=0|1 (default 1).
set -euo pipefail
cd "$(dirname "$0")/.."
SHARED=${1:-../shared/data}
THREADS=${2:-2}
PRESET_FRAMES=${3:-300}
CACHE=${4:-$(mktemp -d)}
NSL=${NSL:-build/bin/nslslam}
ANCHORS=${ANCHORS:-true false}
EXTRA=${EXTRA:-}
PRESETS_TOO=${PRESETS_TOO:-1}
if [ ! -d "$SHARED/real" ]; then echo "real_data.sh: $SHARED/real not found" >&2; exit 2; fi
if [ -n "${RUN_DIR:-}" ]; then OUT=$RUN_DIR; mkdir -p "$OUT"; else OUT=$(mktemp -d); trap 'rm -rf "$OUT"' EXIT; fi
rows=()
# shellcheck source=benchmarks/real_sequences.sh
. benchmarks/real_sequences.sh
for seq in $(real_sequences "$SHARED" "$NSL"); do
  name=$(basename "$seq")
  for anchors in $ANCHORS; do
    "$NSL" --threads "$THREADS" --log-level warn run --sequence "$seq" --depth sensor \
      --out "$OUT/$name-$anchors" --set tracking.anchors=$anchors \
      --set recon.stride=4 $EXTRA > /dev/null 2> "$OUT/$name-$anchors.log"
    row=$(python3 - "$OUT/$name-$anchors" "$name" "$anchors" <<'PY'
import json, sys
d, name, a = sys.argv[1], sys.argv[2], sys.argv[3] == 'true'
m = json.load(open(d + '/metrics.json')); t = json.load(open(d + '/timings.json'))
tr = m['tracking']
print(json.dumps({'sequence': name, 'format': m['format'], 'depth': m['depth_source'], 'anchors': a,
  'frames': m['frames'], 'ate_se3_rmse': m['ate_se3_rmse'],
  'ate_first_frame_rmse': m['ate_first_frame_rmse'],
  'rpe_trans_rmse': m.get('rpe', {}).get('trans_rmse'),
  'rpe_rot_rmse_deg': m.get('rpe', {}).get('rot_rmse_deg'),
  'lost_frames': tr['lost_frames'], 'weak_frames': tr['weak_frames'],
  'retracked_frames': tr['retracked_frames'],
  'max_applied_correction_m': tr['max_applied_correction_m'],
  'max_applied_correction_deg': tr['max_applied_correction_deg'],
  'mean_anchor_count': tr['mean_anchor_count'], 'tracking_fps': t['tracking_fps']}))
PY
)
    echo "$row"
    rows+=("$row")
  done
done
mkdir -p benchmarks/results
RESULT=benchmarks/results/real_data.json
printf '%s\n' "${rows[@]}" | python3 -c "
import json, sys, datetime
rows = [json.loads(l) for l in sys.stdin if l.strip()]
print(json.dumps({'benchmark': 'real_data', 'shared': '$SHARED', 'extra': '$EXTRA',
  'threads': $THREADS, 'date': datetime.date.today().isoformat(), 'rows': rows}, indent=2))
" > "$RESULT"
python3 - "$RESULT" <<'PY'
import json, sys
for r in json.load(open(sys.argv[1]))['rows']:
    print(f"{r['sequence']:<16} anchors {'on ' if r['anchors'] else 'off'}: ATE se3 {r['ate_se3_rmse']:.4f} m, "
          f"first-frame {r['ate_first_frame_rmse']:.4f} m, RPE {r['rpe_trans_rmse'] or float('nan'):.4f} m/s, "
          f"LOST {r['lost_frames']}, weak {r['weak_frames']}, re-tracked {r['retracked_frames']}, "
          f"max correction {r['max_applied_correction_m']:.3f} m, {r['tracking_fps']:.1f} frames/s")
PY
if [ "$PRESETS_TOO" = 1 ]; then
  DEPTH=sgm TAG=handheld SYNTH_EXTRA="--realism handheld" EXTRA="$EXTRA" ANCHORS="$ANCHORS" NSL="$NSL" \
    benchmarks/tracking_presets.sh "$PRESET_FRAMES" "$THREADS" "$CACHE/handheld"
fi
