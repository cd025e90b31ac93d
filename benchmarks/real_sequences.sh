# Sourced by the benchmark scripts: real_sequences SHARED NSL prints, one per line, the sequence
# folders under SHARED/real that nslslam reads and that hold ground-truth poses.
real_sequences() {
  local shared=$1 nsl=$2 seq info gt
  for seq in "$shared"/real/*/; do
    seq=${seq%/}
    info=$("$nsl" --log-level error info --sequence "$seq" 2>/dev/null) || continue
    gt=$(echo "$info" | python3 -c "import json,sys; print(json.load(sys.stdin).get('groundtruth_poses', 0))")
    [ "$gt" -gt 0 ] && echo "$seq"
  done
  return 0
}
