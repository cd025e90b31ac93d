#!/usr/bin/env bash
# report.html in a headless Chromium, offline:
#   chromium_check.sh NSLSLAM PNG_CHECK_PY [REPORT.html]
# Without REPORT.html it synthesises a small sequence and runs it (SGM depth) to get one. Passes
# when
#   1. the page, loaded from file:// with every host name unresolvable (no network), logs nothing
#      to the console (Chromium's --enable-logging=stderr prints each console message as a
#      CONSOLE line) and its script set <div id="report-status"> to "ok" (every plot and the 3D
#      view built, no script error; read from --dump-dom), or "ok-2d" where the browser has no
#      WebGL (the page then shows a message instead of the 3D view, and the test says so);
#   2. with WebGL, dragging, wheeling and double-clicking the 3D view (tests/report/interact.js,
#      appended to a copy of the page) raises no error and logs nothing;
#   3. a 1280x2000 screenshot exists and is not blank: many colours, enough non-background
#      pixels, and the plots' colours (the estimate's orange, the ground truth's blue, the runtime
#      bars' blue) in it. While taking a screenshot Chromium's software GL reports "GPU stall due
#      to ReadPixels" through the page's console: the browser reading its own frame back, not
#      the page, so that notice alone is allowed there.
# Exits 77 (ctest: skipped) when no chromium is installed, 1 on any failure.
set -euo pipefail
NSL=$1
PNG_CHECK=$2
REPORT=${3:-}

CHROMIUM=${CHROMIUM:-}
if [ -z "$CHROMIUM" ]; then
  for c in chromium chromium-browser; do
    if command -v "$c" >/dev/null 2>&1; then CHROMIUM=$(command -v "$c"); break; fi
  done
fi
if [ -z "$CHROMIUM" ]; then
  echo "chromium_check: no chromium installed (scripts/setup.sh installs it): skipped"
  exit 77
fi

TMP=$(mktemp -d)
trap 'rm -rf "$TMP"' EXIT
fail() { echo "chromium_check: FAIL: $*"; exit 1; }

if [ -z "$REPORT" ]; then
  "$NSL" --threads 2 synth --preset room0 --frames 20 --size 212x120 --out "$TMP/seq" \
    >"$TMP/synth.log" 2>&1 || { cat "$TMP/synth.log"; fail "synth"; }
  "$NSL" --threads 2 run --sequence "$TMP/seq" --depth sgm --out "$TMP/run" \
    >"$TMP/run.log" 2>&1 || { cat "$TMP/run.log"; fail "run"; }
  REPORT=$TMP/run/report.html
fi
[ -s "$REPORT" ] || fail "$REPORT missing or empty"
URL="file://$(cd "$(dirname "$REPORT")" && pwd)/$(basename "$REPORT")"

# Software WebGL (SwiftShader) where there is no GPU; a fresh profile per run; no network.
FLAGS=(--headless=new --no-sandbox --disable-gpu --use-angle=swiftshader --enable-unsafe-swiftshader
       --no-first-run --no-default-browser-check --disable-extensions --disable-sync
       --host-resolver-rules="MAP * ~NOTFOUND" --user-data-dir="$TMP/profile"
       --enable-logging=stderr --v=0 --virtual-time-budget=20000)

# 1. The DOM after the scripts ran, and the console.
timeout 180 "$CHROMIUM" "${FLAGS[@]}" --dump-dom "$URL" >"$TMP/dom.html" 2>"$TMP/dom.err" ||
  { tail -20 "$TMP/dom.err"; fail "chromium --dump-dom exited non-zero"; }
if grep -q "CONSOLE" "$TMP/dom.err"; then
  grep "CONSOLE" "$TMP/dom.err"
  fail "the page logged to the console"
fi
STATUS=$(sed -n 's:.*<div id="report-status">\([^<]*\)</div>.*:\1:p' "$TMP/dom.html" | head -1)
case "$STATUS" in
  ok) echo "chromium_check: page status ok (plots and 3D view built)" ;;
  ok-2d) echo "chromium_check: page status ok-2d: this browser has no WebGL, the 3D view shows a message" ;;
  *) fail "page status '$STATUS' (expected ok)" ;;
esac
PLOTS=$(grep -o '<svg class="plot' "$TMP/dom.html" | wc -l)
[ "$PLOTS" -ge 5 ] || fail "only $PLOTS plots in the page"
if [ "$STATUS" = ok ]; then
  grep -q '<div id="view3d-canvas"><canvas' "$TMP/dom.html" || fail "no canvas in the 3D view"
fi

# 2. The 3D view's mouse handling (orbit, pan, zoom, reset, resize) runs without an error: a copy
# of the page with tests/report/interact.js appended, which says "interacted" when done.
if [ "$STATUS" = ok ]; then
  python3 - "$REPORT" "$(dirname "$0")/interact.js" "$TMP/interact.html" <<'PY'
import sys
page, script, out = sys.argv[1:]
html = open(page, encoding='utf-8').read()
extra = '<script>' + open(script, encoding='utf-8').read() + '</script>\n</body>'
open(out, 'w', encoding='utf-8').write(html.replace('</body>', extra, 1))
PY
  rm -rf "$TMP/profile"
  timeout 180 "$CHROMIUM" "${FLAGS[@]}" --dump-dom "file://$TMP/interact.html" >"$TMP/interact.dom" \
    2>"$TMP/interact.err" || { tail -20 "$TMP/interact.err"; fail "chromium (interaction) exited non-zero"; }
  if grep -q "CONSOLE" "$TMP/interact.err"; then
    grep "CONSOLE" "$TMP/interact.err"
    fail "the page logged to the console while its 3D view was dragged"
  fi
  ISTATUS=$(sed -n 's:.*<div id="report-status">\([^<]*\)</div>.*:\1:p' "$TMP/interact.dom" | head -1)
  [ "$ISTATUS" = interacted ] || fail "after dragging the 3D view the page status is '$ISTATUS'"
  echo "chromium_check: the 3D view orbits, pans, zooms and resets without errors"
fi

# 3. The screenshot.
rm -rf "$TMP/profile"
timeout 180 "$CHROMIUM" "${FLAGS[@]}" --window-size=1280,2000 --screenshot="$TMP/shot.png" "$URL" \
  >"$TMP/shot.out" 2>"$TMP/shot.err" || { tail -20 "$TMP/shot.err"; fail "chromium --screenshot exited non-zero"; }
if grep "CONSOLE" "$TMP/shot.err" | grep -v "GL Driver Message (OpenGL, Performance," | grep -q .; then
  grep "CONSOLE" "$TMP/shot.err"
  fail "the page logged to the console while taking the screenshot"
fi
[ -s "$TMP/shot.png" ] || fail "no screenshot"
python3 "$PNG_CHECK" "$TMP/shot.png" --size 1280 2000 --min-colors 64 --min-ink 0.05 \
  --color e6550d:20 --color 3182bd:20 --color 4a7ab5:200 || fail "the screenshot does not show the plots"
if [ -n "${NSL_REPORT_SCREENSHOT:-}" ]; then cp "$TMP/shot.png" "$NSL_REPORT_SCREENSHOT"; fi
echo "chromium_check: PASS ($PLOTS plots, $(stat -c %s "$REPORT") bytes)"
