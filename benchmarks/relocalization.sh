#!/usr/bin/env bash
# Tracking loss and recovery: for each preset sequence in SEQ_CACHE_DIR (made by
# benchmarks/tracking_presets.sh, e.g. the hand-held tier), runs `nslslam run` on the sequence as
# it is, on a copy with frames A..B-1 blacked out (every image all zero) and on a copy with them
# dropped (the camera jumps), and compares ATE se3. Writes
# benchmarks/results/relocalization[_TAG].json and prints a table. The bar (issue 20): the
# blackout's ATE at most twice the uninterrupted run's. The blackout's ATE over the frames it did
# not lose (metrics.json ate.se3_tracked) is given beside it.
# Usage: benchmarks/relocalization.sh SEQ_CACHE_DIR [A:B] [THREADS]   (defaults 100:130, 2)
# Environment: PRESETS="room0 ..." (default every sequence in the cache), DEPTH=sgm|gt (default
# sgm), EXTRA="--set key=value ..." (more run options), TAG=name, RUN_DIR=dir (keep the outputs
# and the perturbed copies; default a temporary folder), NSL=binary (default build/bin/nslslam).
set -euo pipefail
cd "$(dirname "$0")/.."
CACHE=${1:?usage: benchmarks/relocalization.sh SEQ_CACHE_DIR [A:B] [THREADS]}
RANGE=${2:-100:130}
THREADS=${3:-2}
NSL=${NSL:-build/bin/nslslam}
DEPTH=${DEPTH:-sgm}
EXTRA=${EXTRA:-}
PRESETS=${PRESETS:-$(cd "$CACHE" && for d in */; do [ -f "$d/sequence.yaml" ] && echo "${d%/}"; done)}
RESULT=benchmarks/results/relocalization${TAG:+_$TAG}.json
if [ -n "${RUN_DIR:-}" ]; then OUT=$RUN_DIR; mkdir -p "$OUT"; else OUT=$(mktemp -d); trap 'rm -rf "$OUT"' EXIT; fi
rows=()
for p in $PRESETS; do
  for kind in base blackout drop; do
    seq="$CACHE/$p"
    if [ "$kind" != base ]; then
      seq="$OUT/seq-$p-$kind"
      [ -d "$seq" ] || python3 benchmarks/perturb_sequence.py "$CACHE/$p" "$seq" "--$kind" "$RANGE"
    fi
    rm -rf "$OUT/$p-$kind"
    "$NSL" --threads "$THREADS" --log-level warn run --sequence "$seq" --depth "$DEPTH" \
      --out "$OUT/$p-$kind" $EXTRA > "$OUT/$p-$kind.log" 2>&1 || true
  done
  row=$(python3 - "$OUT" "$p" "$RANGE" <<'PY'
import json, os, sys
out, p, rng = sys.argv[1], sys.argv[2], sys.argv[3]
row = {"preset": p, "range": rng}
for kind in ("base", "blackout", "drop"):
    path = f"{out}/{p}-{kind}/metrics.json"
    if not os.path.exists(path):
        row[kind] = {"error": f"no metrics.json (see {out}/{p}-{kind}.log)"}
        continue
    m = json.load(open(path)); t = m["tracking"]
    tracked = m["ate"].get("se3_tracked")
    row[kind] = {"ate_se3_rmse": m["ate"]["se3"]["rmse"], "complete": m.get("complete"),
                 "ate_se3_tracked_rmse": tracked["rmse"] if tracked else None,
                 "frames": m["frames"], "lost_frames": t["lost_frames"],
                 "relocalized_frames": t.get("relocalized_frames"),
                 "bridged_frames": t.get("bridged_frames"),
                 "new_map_frames": t.get("new_map_frames"), "joined_maps": t.get("joined_maps"),
                 "max_applied_correction_m": t.get("max_applied_correction_m")}
base = row["base"].get("ate_se3_rmse")
for kind in ("blackout", "drop"):
    a = row[kind].get("ate_se3_rmse")
    row[kind]["ratio_to_base"] = a / base if a is not None and base else None
    a = row[kind].get("ate_se3_tracked_rmse")
    row[kind]["tracked_ratio_to_base"] = a / base if a is not None and base else None
print(json.dumps(row))
PY
)
  rows+=("$row")
done
mkdir -p benchmarks/results
python3 - "$RESULT" "$NSL" "$CACHE" "$RANGE" "$DEPTH" "$EXTRA" "${rows[@]}" <<'PY'
import json, sys
path, nsl, cache, rng, depth, extra, *rows = sys.argv[1:]
rows = [json.loads(r) for r in rows]
json.dump({"command": f"benchmarks/relocalization.sh {cache} {rng}", "binary": nsl, "depth": depth,
           "extra": extra, "rows": rows}, open(path, "w"), indent=1)
def cm(r, k):
    v = r[k].get("ate_se3_rmse"); return "-" if v is None else f"{100 * v:.2f}"
def ratio(r, k):
    v = r[k].get("ratio_to_base"); return "-" if v is None else f"{v:.2f}x"
def tracked(r, k):
    v = r[k].get("tracked_ratio_to_base"); return "-" if v is None else f"{v:.2f}x"
print("| preset | ATE se3 base (cm) | blackout (cm, ratio, LOST, bridged) | blackout, tracked frames only (ratio) | drop (cm, ratio, LOST, re-localised) |")
print("|---|---|---|---|---|")
for r in rows:
    b, d = r["blackout"], r["drop"]
    print(f"| {r['preset']} | {cm(r, 'base')} | {cm(r, 'blackout')}, {ratio(r, 'blackout')}, "
          f"{b.get('lost_frames', '-')}, {b.get('bridged_frames', '-')} | {tracked(r, 'blackout')} | {cm(r, 'drop')}, "
          f"{ratio(r, 'drop')}, {d.get('lost_frames', '-')}, {d.get('relocalized_frames', '-')} |")
print(f"written {path}")
PY
