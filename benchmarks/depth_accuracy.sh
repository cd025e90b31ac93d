#!/bin/bash
# Depth accuracy of nslslam's SGM vs OpenCV's StereoSGBM on the 8 synthetic presets (projector
# mode, 848x480), same frames, same disparity range. Writes benchmarks/results/depth_sgm_accuracy.json.
#   benchmarks/depth_accuracy.sh [FRAMES=20] [WORK=/tmp/nsl_depth_accuracy] [MODES="3way sgbm hh"]
#   [PRESETS="room0 ... office4"] [OUT=benchmarks/results/depth_sgm_accuracy.json]
# Needs a build with -DNSL_BUILD_BENCHMARKS=ON (build/bin/nslslam, build/bin/sgm_peer); with
# MODES="" (nslslam's SGM alone) build/bin/nslslam is enough.
set -euo pipefail
cd "$(dirname "$0")/.."
FRAMES=${1:-20}
WORK=${2:-/tmp/nsl_depth_accuracy}
MODES=${MODES-3way sgbm hh}
PRESETS=${PRESETS:-room0 room1 room2 office0 office1 office2 office3 office4}
NSL=build/bin/nslslam
PEER=build/bin/sgm_peer
OUT=${OUT:-benchmarks/results/depth_sgm_accuracy.json}
mkdir -p "$WORK" benchmarks/results
for p in $PRESETS; do
  S=$WORK/$p/seq
  [ -s $S/sequence.yaml ] || $NSL --log-level warn synth --preset $p --frames $FRAMES --size 848x480 --out $S >/dev/null
  $NSL --threads 2 --log-level warn depth --sequence $S --decoder sgm --out $WORK/$p/sgm > $WORK/$p/sgm.run.json
  $NSL --log-level warn eval depth --sequence $S --depth $WORK/$p/sgm > $WORK/$p/sgm.eval.json
  for m in $MODES; do
    $PEER sgbm-depth --sequence $S --out $WORK/$p/cv_$m --mode $m --threads 2 > $WORK/$p/cv_$m.run.json
    $NSL --log-level warn eval depth --sequence $S --depth $WORK/$p/cv_$m > $WORK/$p/cv_$m.eval.json
    # Both on the pixels both return (OpenCV leaves a band of numDisparities columns empty).
    $NSL --log-level warn eval depth --sequence $S --depth $WORK/$p/cv_$m --common-with $WORK/$p/sgm > $WORK/$p/cv_$m.common.eval.json
    $NSL --log-level warn eval depth --sequence $S --depth $WORK/$p/sgm --common-with $WORK/$p/cv_$m > $WORK/$p/sgm_on_cv_$m.common.eval.json
  done
  echo "$p done" >&2
done
python3 - "$WORK" "$FRAMES" "$MODES" "$PRESETS" > $OUT <<'PY'
import json, sys
work, frames, modes, presets = sys.argv[1], int(sys.argv[2]), sys.argv[3].split(), sys.argv[4].split()
keys = ["rmse", "mae", "median_abs_error", "absrel", "delta_105", "valid_fraction"]
out = {"frames_per_preset": frames, "size": "848x480", "mode": "projector", "metric": "pooled over frames",
       "methods": {}}
for meth in ["sgm"] + ["cv_" + m for m in modes]:
    rows = {}
    for p in presets:
        e = json.load(open(f"{work}/{p}/{meth}.eval.json"))["pooled"]
        r = json.load(open(f"{work}/{p}/{meth}.run.json"))
        rows[p] = {k: e[k] for k in keys}
        rows[p]["ms_per_frame"] = r["ms_per_frame"]
    rows["mean"] = {k: sum(rows[p][k] for p in presets) / len(presets) for k in keys + ["ms_per_frame"]}
    out["methods"][meth] = rows
# Common support: each OpenCV mode and ours on the pixels both return.
out["common_support"] = {}
for m in modes:
    pair = {}
    for name, f in [("sgm", "sgm_on_cv_" + m), ("cv_" + m, "cv_" + m)]:
        rows = {p: {k: json.load(open(f"{work}/{p}/{f}.common.eval.json"))["pooled"][k] for k in keys}
                for p in presets}
        rows["mean"] = {k: sum(rows[p][k] for p in presets) / len(presets) for k in keys}
        pair[name] = rows
    out["common_support"]["cv_" + m] = pair
print(json.dumps(out, indent=2))
PY
echo "wrote $OUT" >&2
