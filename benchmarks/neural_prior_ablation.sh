#!/bin/bash
# Does the prior earn its place (issue 18)? The same decoder recipe trained with the frozen prior
# in its context (the shipped way), as a post-hoc refinement (NSL's way) and without it: same data,
# prior, batches and seed. Prints the validations the three runs have in common (EPE, share off by
# more than 1 px, depth RMSE / MAE) and writes them to benchmarks/results/neural_prior_ablation.json.
# A run folder that exists is resumed, so a long ablation can be run a piece at a time
# (MAX_SECONDS per variant and call).
#   benchmarks/neural_prior_ablation.sh DATA PRIOR_WEIGHTS [STEPS=3400] [RUNS=/tmp/nsl_prior_ablation]
#   DATA holds train/ and val/ (scripts/make_depth_data.sh); env: VARIANTS="context posthoc none",
#   MAX_SECONDS=0 (per variant and call), VALIDATE_EVERY=250, RUN_context=DIR (use an existing run for a variant, e.g.
#   the shipped weights' run), NSL=build/bin/nslslam, OUT=...
set -euo pipefail
cd "$(dirname "$0")/.."
DATA=$1
PRIOR=$2
STEPS=${3:-3400}
RUNS=${4:-/tmp/nsl_prior_ablation}
VARIANTS=${VARIANTS:-context posthoc none}
MAX_SECONDS=${MAX_SECONDS:-0}
VALIDATE_EVERY=${VALIDATE_EVERY:-250}
NSL=${NSL:-build/bin/nslslam}
OUT=${OUT:-benchmarks/results/neural_prior_ablation.json}
mkdir -p "$RUNS" "$(dirname "$OUT")"
dirs=()
for v in $VARIANTS; do
  var=RUN_$v
  dir=${!var:-$RUNS/$v}
  dirs+=("$v=$dir")
  [ -n "${!var:-}" ] && continue
  "$NSL" --threads 2 --log-level warn train-depth --stage decoder --prior "$v" --prior-weights "$PRIOR" \
    --data "$DATA/train" --val "$DATA/val" --out "$dir" --steps "$STEPS" --batch 4 \
    --frame-stride 1 --validate-every "$VALIDATE_EVERY" --max-seconds "$MAX_SECONDS" > "$dir.json"
  echo "$v: $(python3 -c "import json,sys; print(json.load(open(sys.argv[1]))['step'])" "$dir.json") steps" >&2
done
python3 - "${dirs[@]}" > "$OUT" <<'PY'
import json, sys
runs = dict(a.split("=", 1) for a in sys.argv[1:])
vals = {}
for v, d in runs.items():
    rows = [json.loads(l) for l in open(d + "/train_log.jsonl")]
    vals[v] = {r["step"]: r for r in rows if r.get("event") == "validation"}
common = sorted(set.intersection(*(set(s) for s in vals.values())))
keys = ["epe_px", "bad1", "depth_rmse_m", "depth_mae_m", "valid"]
out = {"runs": runs, "steps": common,
       "validation": {v: {str(s): {k: vals[v][s][k] for k in keys} for s in common} for v in runs}}
print(json.dumps(out, indent=2))
print(f"{'step':>6} " + " ".join(f"{v + ' ' + k:>22}" for v in runs for k in keys[:3]), file=sys.stderr)
for s in common:
    print(f"{s:>6} " + " ".join(f"{vals[v][s][k]:>22.4f}" for v in runs for k in keys[:3]), file=sys.stderr)
PY
echo "wrote $OUT" >&2
