#!/usr/bin/env bash
# Whole-run throughput (issue 19): on one sequence, the time of `nslslam depth` alone (decoding
# and writing the depth PNGs) against `nslslam run` on the same frames, with the frames decoded
# ahead of tracking (pipeline.prefetch 2, the default) and in turn (prefetch 0), each run
# REPEAT times, alternated so that a changing machine load falls on all of them alike. Writes
# benchmarks/results/throughput[_TAG].json (every run's wall time, the run's stage seconds,
# frames/s, ATE se3 where the sequence has ground truth) and prints the medians and the ratio
# run / depth (the bar: <= 1.5; and >= 20.9 frames/s, the paper's GPU figure).
# Usage: benchmarks/throughput.sh SEQUENCE [FRAMES] [THREADS] [REPEAT]   (defaults 150, 2, 3)
# Environment: DEPTH=sgm (the run's depth source), EXTRA="--set key=value ..." (every run),
# TAG=name, RUN_DIR=dir (keep the outputs), NSL=binary (default build/bin/nslslam).
set -euo pipefail
cd "$(dirname "$0")/.."
SEQ=${1:?usage: benchmarks/throughput.sh SEQUENCE [FRAMES] [THREADS] [REPEAT]}
FRAMES=${2:-150}
THREADS=${3:-2}
REPEAT=${4:-3}
NSL=${NSL:-build/bin/nslslam}
DEPTH=${DEPTH:-sgm}
EXTRA=${EXTRA:-}
RESULT=benchmarks/results/throughput${TAG:+_$TAG}.json
if [ -n "${RUN_DIR:-}" ]; then OUT=$RUN_DIR; mkdir -p "$OUT"; else OUT=$(mktemp -d); trap 'rm -rf "$OUT"' EXIT; fi
rows=()
timed() {  # kind, out dir, command... -> one JSON row
  local kind=$1 dir=$2
  shift 2
  local t0 t1
  t0=$(date +%s.%N)
  "$@" >"$dir.stdout" 2>"$dir.stderr" || { echo "throughput.sh: $kind failed, see $dir.stderr" >&2; exit 1; }
  t1=$(date +%s.%N)
  python3 - "$kind" "$dir" "$t0" "$t1" <<'PY'
import json, os, sys
kind, d, t0, t1 = sys.argv[1], sys.argv[2], float(sys.argv[3]), float(sys.argv[4])
row = {'kind': kind, 'wall_s': t1 - t0}
if os.path.exists(d + '/timings.json'):
    t = json.load(open(d + '/timings.json'))
    row.update({k: v for k, v in t.items() if k.endswith('_s') or k.endswith('per_second')})
    row['frames'] = t['frames']
    m = json.load(open(d + '/metrics.json'))
    if 'ate' in m: row['ate_se3_rmse'] = m['ate']['se3']['rmse']
print(json.dumps(row))
PY
}
for r in $(seq 1 "$REPEAT"); do
  rows+=("$(timed depth "$OUT/depth$r" "$NSL" --threads "$THREADS" --log-level warn depth \
    --sequence "$SEQ" --frames "$FRAMES" --out "$OUT/depth$r")")
  for prefetch in 2 0; do
    # shellcheck disable=SC2086
    rows+=("$(timed "run_prefetch$prefetch" "$OUT/run$prefetch-$r" "$NSL" --threads "$THREADS" \
      --log-level warn run --sequence "$SEQ" --depth "$DEPTH" --frames "$FRAMES" \
      --set pipeline.prefetch=$prefetch $EXTRA --out "$OUT/run$prefetch-$r")")
  done
done
mkdir -p benchmarks/results
printf '%s\n' "${rows[@]}" >"$OUT/rows.jsonl"
python3 - "$RESULT" "$SEQ" "$FRAMES" "$THREADS" "$OUT/rows.jsonl" <<'PY'
import json, statistics, sys
result, seq, frames, threads = sys.argv[1], sys.argv[2], int(sys.argv[3]), int(sys.argv[4])
rows = [json.loads(l) for l in open(sys.argv[5]) if l.strip()]
med = lambda kind, key='wall_s': statistics.median(r[key] for r in rows if r['kind'] == kind)
summary = {'depth_wall_s': med('depth')}
for kind in ('run_prefetch2', 'run_prefetch0'):
    summary[kind] = {'wall_s': med(kind), 'ratio_to_depth': med(kind) / summary['depth_wall_s'],
                     'frames_per_second': med(kind, 'frames_per_second'),
                     'loop_frames_per_second': med(kind, 'loop_frames_per_second')}
json.dump({'sequence': seq, 'frames': frames, 'threads': threads, 'summary': summary, 'rows': rows},
          open(result, 'w'), indent=1)
print(json.dumps(summary, indent=1))
PY
echo "wrote $RESULT"
