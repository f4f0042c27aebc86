#!/usr/bin/env bash
# A picture of a run's report.html as a browser shows it: headless Chromium (Debian:
# `apt-get install chromium`) loads the page from disk, with no network, and writes a PNG.
#
#   scripts/screenshot_report.sh runs/cartpole-1765600000 [report.png]
#
# The page is self-contained (images inlined), so what the picture shows is what a person
# who opens the file sees; check it after changing learn/run/report.rs.
set -euo pipefail
run=${1:?usage: screenshot_report.sh RUN_DIR [OUT.png]}
out=${2:-$run/report.png}
page=$(realpath "$run/report.html")
browser=$(command -v chromium || command -v chromium-browser || command -v google-chrome || true)
[ -n "$browser" ] || { echo "no Chromium found: apt-get install chromium" >&2; exit 1; }
# --no-sandbox: root in a container has no user namespace for Chromium's sandbox.
"$browser" --headless --no-sandbox --disable-gpu --hide-scrollbars --window-size=1000,2600 \
  --screenshot="$(realpath -m "$out")" "file://$page" 2>/dev/null
echo "wrote $out"
