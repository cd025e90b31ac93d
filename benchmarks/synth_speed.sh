#!/usr/bin/env bash
# Whole-sequence synthesis speed: every procedural preset at 848x480 through `nslslam synth`,
# projector and stereo mode. Writes benchmarks/results/synth_speed.json and prints a table.
# Usage: benchmarks/synth_speed.sh [FRAMES] [THREADS]   (defaults 90, 2)
set -euo pipefail
cd "$(dirname "$0")/.."
FRAMES=${1:-90}
THREADS=${2:-2}
NSL=build/bin/nslslam
OUT=$(mktemp -d)
trap 'rm -rf "$OUT"' EXIT
rows=()
for mode in projector stereo; do
  for p in room0 room1 room2 office0 office1 office2 office3 office4; do
    "$NSL" --threads "$THREADS" --log-level warn synth --preset "$p" --frames "$FRAMES" \
      --size 848x480 --mode "$mode" --out "$OUT/$p" > "$OUT/$p.json"
    fps=$(python3 -c "import json;print(round(json.load(open('$OUT/$p.json'))['frames_per_second'],2))")
    echo "$mode $p $fps frames/s"
    rows+=("{\"mode\":\"$mode\",\"preset\":\"$p\",\"frames\":$FRAMES,\"frames_per_second\":$fps}")
    rm -rf "${OUT:?}/$p"
  done
done
json="{\"benchmark\":\"synth_speed\",\"size\":\"848x480\",\"threads\":$THREADS,\"date\":\"$(date -u +%F)\",\"rows\":[$(IFS=,; echo "${rows[*]}")]}"
mkdir -p benchmarks/results
echo "$json" | python3 -m json.tool > benchmarks/results/synth_speed.json
python3 - <<'PY'
import json
d = json.load(open('benchmarks/results/synth_speed.json'))
for mode in ('projector', 'stereo'):
    r = [x['frames_per_second'] for x in d['rows'] if x['mode'] == mode]
    print(f"{mode}: mean {sum(r)/len(r):.2f} frames/s, min {min(r):.2f}")
PY
