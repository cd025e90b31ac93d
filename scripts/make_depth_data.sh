#!/usr/bin/env bash
# Synthesises the neural decoder's training (or validation) data: short sequences over the 8
# presets with seeds from FIRST_SEED on (the benchmarks use seeds below 1000), both modes, both
# realism tiers and three patterns (procedural d435, kinect, and the real D435 pattern where
# ../shared/data/patterns/D435.png exists).
#
#   scripts/make_depth_data.sh OUT [SEQUENCES=48] [FRAMES=12] [FIRST_SEED=1000]
#
# Every sequence goes to OUT/NNN_<preset>_<mode>_<realism>_<pattern>; one that exists is kept.
set -euo pipefail
out=${1:?usage: make_depth_data.sh OUT [SEQUENCES] [FRAMES] [FIRST_SEED]}
count=${2:-48}
frames=${3:-12}
first_seed=${4:-1000}
here=$(cd "$(dirname "$0")/.." && pwd)
nsl=${NSL:-$here/build/bin/nslslam}
d435=${D435_PATTERN:-$here/../shared/data/patterns/D435.png}
presets=(room0 room1 room2 office0 office1 office2 office3 office4)
mkdir -p "$out"
for ((k = 0; k < count; ++k)); do
  preset=${presets[k % 8]}
  seed=$((first_seed + k))
  mode=projector
  ((k % 4 == 3)) && mode=stereo
  realism=easy
  (((k / 2) % 2 == 1)) && realism=handheld
  pattern=d435
  ((k % 5 == 2)) && pattern=kinect
  if ((k % 5 == 4)) && [[ -f $d435 ]]; then pattern=$d435; fi
  tag=$(basename "$pattern" .png)
  dir=$(printf '%s/%03d_%s_%s_%s_%s' "$out" "$k" "$preset" "$mode" "$realism" "$tag")
  [[ -f $dir/sequence.yaml ]] && continue
  # 6 frames/s: five times the motion of 30 between frames, so a short sequence sees more views.
  "$nsl" --log-level warn synth --preset "$preset" --seed "$seed" --frames "$frames" --fps 6 \
    --mode "$mode" --realism "$realism" --pattern "$pattern" --out "$dir.tmp" > /dev/null
  rm -rf "$dir" && mv "$dir.tmp" "$dir"
  echo "$dir"
done
