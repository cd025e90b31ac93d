#!/bin/bash
# The neural decoder against SGM, same frames: the 8 presets at held-out seeds (training data uses
# seeds from 1000 on) on both tiers (easy, and --realism handheld), and the real D435i pair
# against the camera's own depth. Writes benchmarks/results/neural_depth.json.
#   benchmarks/neural_depth.sh [FRAMES=20] [WORK=/tmp/nsl_neural_depth]
#   env: TIERS="easy handheld", PRESETS="room0 ... office4", SEED=0, DECODERS="sgm neural",
#        NEURAL_SET="" (e.g. "--set depth.neural.weights=W.pt"), OUT=...
set -euo pipefail
cd "$(dirname "$0")/.."
FRAMES=${1:-20}
WORK=${2:-/tmp/nsl_neural_depth}
TIERS=${TIERS:-easy handheld}
PRESETS=${PRESETS:-room0 room1 room2 office0 office1 office2 office3 office4}
SEED=${SEED:-0}
DECODERS=${DECODERS:-sgm neural}
NEURAL_SET=${NEURAL_SET:-}
NSL=${NSL:-build/bin/nslslam}
OUT=${OUT:-benchmarks/results/neural_depth.json}
REAL=../shared/data/real/d435i_pair/emitter_on
mkdir -p "$WORK" "$(dirname "$OUT")"
decode() {  # SEQ DECODER OUT_DIR [ARGS...]
  local seq=$1 dec=$2 out=$3
  shift 3
  local extra=()
  [ "$dec" = neural ] && extra=($NEURAL_SET)
  $NSL --threads 2 --log-level warn depth --sequence "$seq" --decoder "$dec" --out "$out" \
    "${extra[@]}" "$@" > "$out.run.json"
  $NSL --log-level warn eval depth --sequence "$seq" --depth "$out" "$@" > "$out.eval.json"
}
for t in $TIERS; do
  for p in $PRESETS; do
    S=$WORK/$t/$p/seq
    [ -s $S/sequence.yaml ] || $NSL --log-level warn synth --preset $p --seed $SEED \
      --frames $FRAMES --realism $t --out $S > /dev/null
    for d in $DECODERS; do decode $S $d $WORK/$t/$p/$d; done
    echo "$t $p done" >&2
  done
done
if [ -f $REAL/left.png ]; then
  for d in $DECODERS; do
    mkdir -p $WORK/real
    decode $REAL $d $WORK/real/$d --set sequence.calibration=docs/examples/d435i_calibration.yaml
  done
fi
python3 - "$WORK" "$FRAMES" "$TIERS" "$PRESETS" "$DECODERS" "$SEED" > $OUT <<'PY'
import json, os, sys
work, frames, tiers, presets, decoders, seed = sys.argv[1], int(sys.argv[2]), sys.argv[3].split(), \
    sys.argv[4].split(), sys.argv[5].split(), int(sys.argv[6])
keys = ["rmse", "mae", "median_abs_error", "absrel", "delta_105", "valid_fraction"]
out = {"frames_per_preset": frames, "seed": seed, "size": "848x480", "metric": "pooled over frames",
       "tiers": {}}
def row(prefix):
    e = json.load(open(prefix + ".eval.json"))["pooled"]
    r = json.load(open(prefix + ".run.json"))
    d = {k: e[k] for k in keys}
    d["ms_per_frame"] = r["ms_per_frame"]
    return d
for t in tiers:
    tier = {}
    for dec in decoders:
        rows = {p: row(f"{work}/{t}/{p}/{dec}") for p in presets}
        rows["mean"] = {k: sum(rows[p][k] for p in presets) / len(presets) for k in keys + ["ms_per_frame"]}
        tier[dec] = rows
    if "sgm" in tier and "neural" in tier:
        tier["neural_over_sgm_rmse"] = tier["neural"]["mean"]["rmse"] / tier["sgm"]["mean"]["rmse"]
    out["tiers"][t] = tier
if os.path.exists(f"{work}/real/sgm.eval.json"):
    out["d435i_emitter_on"] = {dec: row(f"{work}/real/{dec}") for dec in decoders
                               if os.path.exists(f"{work}/real/{dec}.eval.json")}
print(json.dumps(out, indent=2))
PY
echo "wrote $OUT" >&2
