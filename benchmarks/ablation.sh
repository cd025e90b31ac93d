#!/usr/bin/env bash
# The paper's ablation (issue 17), now a thin wrapper around `nslslam ablate` (issue 19;
# docs/ablation.md), which runs the rows, writes ablation.json / ablation.md with the paper's
# numbers beside ours, and is the way to run it by hand:
#   build/bin/nslslam --threads 2 ablate --presets all --tier handheld --frames 120 --depth sgm \
#     --target depth --out DIR
# This script runs it per tier on the 8 presets (TIERS: easy and/or the hand-held realism tier,
# DEPTH depth) and on the real sequences under SHARED/real with ground truth (the sensor's depth),
# five rows:
#   1 depth + mapper, anchors off, no backend   2 + anchors   3 + backend, no feedback
#   4 + hard feedback                           5 + soft feedback
# each tracking against TARGET (gaussian: the optimised Gaussian map, as in the paper; depth: the
# unoptimised depth keyframes). Writes benchmarks/results/ablation[_TAG].json (one row per run:
# tier, sequence, row, ATE se3 and first-frame, F-score where a scene mesh exists, LOST frames,
# loops, feedback events, tracking frames/s, seconds) and prints the mean ATE per tier and row;
# each `nslslam ablate` leaves its own ablation.md in RUN_DIR/<tier>/.
# Usage: benchmarks/ablation.sh [FRAMES] [THREADS] [SEQ_CACHE_DIR]   (defaults 120, 2, tmp)
# Environment: TIERS="easy handheld", ROWS="1 2 3 4 5", TARGET=gaussian|depth (default gaussian),
# DEPTH=sgm|gt (presets; default sgm), PRESETS="room0 ...", SHARED=../shared/data (REAL=0 skips the
# real sequences), EXTRA="--set ..." (every run), TAG=name, RUN_DIR=dir (keep outputs), NSL=binary.
# Sequences are synthesised into SEQ_CACHE_DIR/<tier>/<preset> unless they exist there (with the
# frame count and size asked for).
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
RESULT=benchmarks/results/ablation${TAG:+_$TAG}.json
if [ -n "${RUN_DIR:-}" ]; then OUT=$RUN_DIR; mkdir -p "$OUT"; else OUT=$(mktemp -d); trap 'rm -rf "$OUT"' EXIT; fi
mkdir -p "$CACHE"
CACHE=$(cd "$CACHE" && pwd)

read -ra row_list <<< "$ROWS"
read -ra preset_list <<< "$PRESETS"
rows=$(IFS=,; echo "${row_list[*]}")
presets=$(IFS=,; echo "${preset_list[*]}")
status=0
parts=()
for tier in $TIERS; do
  mkdir -p "$OUT/$tier"
  # ablate keeps its sequences in OUT/sequences/<tier>/<preset>: the cache's layout.
  [ -e "$OUT/$tier/sequences" ] || ln -s "$CACHE" "$OUT/$tier/sequences"
  # shellcheck disable=SC2086
  "$NSL" --threads "$THREADS" --log-level warn $EXTRA ablate --presets "$presets" --tier "$tier" \
    --frames "$FRAMES" --size 848x480 --depth "$DEPTH" --target "$TARGET" --rows "$rows" \
    --out "$OUT/$tier" > /dev/null || status=$?
  parts+=("$tier=$OUT/$tier/ablation.json")
done
if [ "$REAL" = 1 ] && [ -d "$SHARED/real" ]; then
  # shellcheck source=benchmarks/real_sequences.sh
  . benchmarks/real_sequences.sh
  seqs=()
  for seq in $(real_sequences "$SHARED" "$NSL"); do seqs+=(--sequence "$seq"); done
  if [ ${#seqs[@]} -gt 0 ]; then
    # shellcheck disable=SC2086
    "$NSL" --threads "$THREADS" --log-level warn --set recon.stride=8 --set recon.voxel_size=0.05 \
      $EXTRA ablate "${seqs[@]}" --depth sensor --target "$TARGET" --rows "$rows" \
      --out "$OUT/real" > /dev/null || status=$?
    parts+=("real=$OUT/real/ablation.json")
  fi
fi
mkdir -p benchmarks/results
python3 - "$RESULT" "$TARGET" "$DEPTH" "$EXTRA" "$THREADS" "$FRAMES" "${parts[@]}" <<'PY'
import datetime, json, sys
result, target, depth, extra, threads, frames = sys.argv[1:7]
rows = []
for part in sys.argv[7:]:
    tier, path = part.split('=', 1)
    for r in json.load(open(path))['rows']:
        rows.append({'tier': tier, 'sequence': r['sequence'], 'row': r['row'], 'status': r['status'],
                     'frames': r.get('frames'), 'ate_se3_rmse': r.get('ate_se3_rmse'),
                     'ate_first_frame_rmse': r.get('ate_first_frame_rmse'), 'fscore': r.get('fscore'),
                     'lost_frames': r.get('lost_frames'), 'loops': r.get('loops'),
                     'feedback_events': r.get('feedback_events'),
                     'feedback_keyframes': r.get('feedback_keyframes'),
                     'tracking_fps': r.get('tracking_fps'), 'seconds': r.get('seconds')})
d = {'benchmark': 'ablation', 'target': target, 'depth': depth, 'extra': extra,
     'threads': int(threads), 'frames': int(frames), 'date': datetime.date.today().isoformat(),
     'rows': rows}
json.dump(d, open(result, 'w'), indent=2)
names = {1: 'depth + mapper', 2: '+ anchors', 3: '+ backend, no feedback', 4: '+ hard feedback',
         5: '+ soft feedback'}
for tier in dict.fromkeys(r['tier'] for r in rows):
    for row in sorted({r['row'] for r in rows if r['tier'] == tier}):
        r = [x for x in rows if x['tier'] == tier and x['row'] == row and x['status'] == 'complete']
        n = len(r)
        if n == 0:
            print(f"{tier:9s} {row} {names[row]:24s} no complete run")
            continue
        print(f"{tier:9s} {row} {names[row]:24s} ATE se3 {sum(x['ate_se3_rmse'] for x in r) / n * 100:6.2f} cm"
              f"  first-frame {sum(x['ate_first_frame_rmse'] for x in r) / n * 100:6.2f} cm"
              f"  LOST {sum(x['lost_frames'] for x in r)}  {sum(x['seconds'] for x in r):7.1f} s  ({n} runs)")
PY
exit $status
