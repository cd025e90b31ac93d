#!/usr/bin/env bash
# The paper's ablation (issue 17): on the 8 presets (TIERS: easy and/or the hand-held realism
# tier, DEPTH depth) and on the real sequences under SHARED/real with ground truth (the sensor's
# depth), five rows:
#   1 depth + mapper, anchors off, no backend   2 + anchors   3 + backend, no feedback
#   4 + hard feedback                           5 + soft feedback
# each tracking against TARGET (gaussian: the optimised Gaussian map, as in the paper; depth: the
# unoptimised depth keyframes). Writes benchmarks/results/ablation[_TAG].json (one row per run:
# ATE se3 and first-frame, F-score where a scene mesh exists, LOST frames, loops, feedback events,
# tracking frames/s, seconds) and prints the mean ATE per tier and row.
# Usage: benchmarks/ablation.sh [FRAMES] [THREADS] [SEQ_CACHE_DIR]   (defaults 120, 2, tmp)
# Environment: TIERS="easy handheld", ROWS="1 2 3 4 5", TARGET=gaussian|depth (default gaussian),
# DEPTH=sgm|gt (presets; default sgm), PRESETS="room0 ...", SHARED=../shared/data (REAL=0 skips the
# real sequences), EXTRA="--set ..." (every run), TAG=name, RUN_DIR=dir (keep outputs), NSL=binary.
# Sequences are synthesised into SEQ_CACHE_DIR/<tier>/<preset> unless they exist there.
set -euo pipefail
cd "$(dirname "$0")/.."
FRAMES=${1:-120}
THREADS=${2:-2}
CACHE=${3:-$(mktemp -d)}
NSL=${NSL:-build/bin/nslslam}
TIERS=${TIERS-easy handheld}  # TIERS="" runs the real sequences only
ROWS=${ROWS:-1 2 3 4 5}
TARGET=${TARGET:-gaussian}
DEPTH=${DEPTH:-sgm}
PRESETS=${PRESETS:-room0 room1 room2 office0 office1 office2 office3 office4}
SHARED=${SHARED:-../shared/data}
REAL=${REAL:-1}
EXTRA=${EXTRA:-}
case "$TARGET" in
  gaussian) MAPPING=true ;;
  depth) MAPPING=false ;;
  *) echo "ablation.sh: TARGET must be gaussian or depth, got '$TARGET'" >&2; exit 2 ;;
esac
RESULT=benchmarks/results/ablation${TAG:+_$TAG}.json
if [ -n "${RUN_DIR:-}" ]; then OUT=$RUN_DIR; mkdir -p "$OUT"; else OUT=$(mktemp -d); trap 'rm -rf "$OUT"' EXIT; fi

row_options() {
  case "$1" in
    1) echo "--set tracking.anchors=false --set backend.enabled=false" ;;
    2) echo "--set tracking.anchors=true --set backend.enabled=false" ;;
    3) echo "--set tracking.anchors=true --set backend.enabled=true --set backend.feedback=none" ;;
    4) echo "--set tracking.anchors=true --set backend.enabled=true --set backend.feedback=hard" ;;
    5) echo "--set tracking.anchors=true --set backend.enabled=true --set backend.feedback=soft" ;;
    *) echo "ablation.sh: unknown row '$1' (1-5)" >&2; exit 2 ;;
  esac
}

summarise() {  # run dir, tier, sequence, row, seconds -> one JSON row
  python3 - "$@" <<'PY'
import json, sys
d, tier, seq, row, secs = sys.argv[1], sys.argv[2], sys.argv[3], int(sys.argv[4]), float(sys.argv[5])
m = json.load(open(d + '/metrics.json')); t = json.load(open(d + '/timings.json'))
b = m.get('backend', {})
print(json.dumps({'tier': tier, 'sequence': seq, 'row': row, 'frames': m['frames'],
  'ate_se3_rmse': m['ate']['se3']['rmse'], 'ate_first_frame_rmse': m['ate']['first_frame']['rmse'],
  'fscore': m.get('reconstruction', {}).get('fscore'), 'lost_frames': m['tracking']['lost_frames'],
  'loops': b.get('loops'), 'feedback_events': b.get('feedback_events'),
  'feedback_keyframes': b.get('feedback_keyframes'), 'tracking_fps': t['tracking_fps'],
  'seconds': secs}))
PY
}

rows=()
run_one() {  # tier, sequence name, sequence dir, depth, row, extra options
  local tier=$1 name=$2 seq=$3 depth=$4 row=$5 more=$6 dir="$OUT/$1-$2-$5"
  local start end
  start=$(date +%s%N)
  # shellcheck disable=SC2046,SC2086
  "$NSL" --threads "$THREADS" --log-level warn run --sequence "$seq" --depth "$depth" \
    --out "$dir" --set mapping.enabled=$MAPPING $(row_options "$row") $more $EXTRA \
    > /dev/null 2> "$dir.log"
  end=$(date +%s%N)
  local r
  r=$(summarise "$dir" "$tier" "$name" "$row" "$(((end - start) / 1000000))e-3")
  echo "$r"
  rows+=("$r")
}

for tier in $TIERS; do
  case "$tier" in
    easy) synth_extra="" ;;
    handheld) synth_extra="--realism handheld" ;;
    *) echo "ablation.sh: unknown tier '$tier' (easy | handheld)" >&2; exit 2 ;;
  esac
  for p in $PRESETS; do
    seq="$CACHE/$tier/$p"
    if [ ! -f "$seq/sequence.yaml" ]; then
      mkdir -p "$CACHE/$tier"
      # shellcheck disable=SC2086
      "$NSL" --threads "$THREADS" --log-level warn synth --preset "$p" --frames "$FRAMES" \
        --size 848x480 $synth_extra --out "$seq" > /dev/null
    fi
    for row in $ROWS; do run_one "$tier" "$p" "$seq" "$DEPTH" "$row" "--frames $FRAMES"; done
  done
done
if [ "$REAL" = 1 ] && [ -d "$SHARED/real" ]; then
  # shellcheck source=benchmarks/real_sequences.sh
  . benchmarks/real_sequences.sh
  for seq in $(real_sequences "$SHARED" "$NSL"); do
    name=$(basename "$seq")
    for row in $ROWS; do
      run_one real "$name" "$seq" sensor "$row" "--set recon.stride=8 --set recon.voxel_size=0.05"
    done
  done
fi
mkdir -p benchmarks/results
printf '%s\n' "${rows[@]}" | python3 -c "
import json, sys, datetime
rows = [json.loads(l) for l in sys.stdin if l.strip()]
print(json.dumps({'benchmark': 'ablation', 'target': '$TARGET', 'depth': '$DEPTH', 'extra': '$EXTRA',
  'threads': $THREADS, 'frames': $FRAMES, 'date': datetime.date.today().isoformat(), 'rows': rows},
  indent=2))
" > "$RESULT"
python3 - "$RESULT" <<'PY'
import json, sys
d = json.load(open(sys.argv[1]))
names = {1: 'depth + mapper', 2: '+ anchors', 3: '+ backend, no feedback', 4: '+ hard feedback',
         5: '+ soft feedback'}
for tier in dict.fromkeys(r['tier'] for r in d['rows']):
    for row in sorted({r['row'] for r in d['rows'] if r['tier'] == tier}):
        r = [x for x in d['rows'] if x['tier'] == tier and x['row'] == row]
        n = len(r)
        print(f"{tier:9s} {row} {names[row]:24s} ATE se3 {sum(x['ate_se3_rmse'] for x in r) / n * 100:6.2f} cm"
              f"  first-frame {sum(x['ate_first_frame_rmse'] for x in r) / n * 100:6.2f} cm"
              f"  LOST {sum(x['lost_frames'] for x in r)}  {sum(x['seconds'] for x in r):7.1f} s  ({n} runs)")
PY
