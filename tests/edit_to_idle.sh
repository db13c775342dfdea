#!/usr/bin/env bash
# The real window: how long from pressing I on a second key to the status
# bar's "idle" (all answers in). Needs xvfb, xdotool and python3;
# run from the repository root after `cargo build --release`:
#   tests/edit_to_idle.sh CLIP [ENV=VALUE ...]     e.g. NEMF_SIMD=avx2
# Keys: frame 0, then the frame under a fixed spot of the ruler (x = 678 in
# the default 1440×900 window: frame 120 of a 280-frame clip). The status
# bar's first word is polled every 10 ms (tests/status_probe.py, libX11).
# Prints "seconds=…".
set -u
clip="$1"; shift
out="$(mktemp -d)"
export DISPLAY="${DISPLAY:-:99}" XDG_RUNTIME_DIR="${XDG_RUNTIME_DIR:-$out}"
pgrep -x Xvfb >/dev/null || { Xvfb "$DISPLAY" -screen 0 1440x900x24 >/dev/null 2>&1 & sleep 2; }
env "$@" NEMF_STUDIO_HOME="$out/home" ./target/release/nemf studio "$clip" >"$out/studio.log" 2>&1 &
pid=$!
sleep 12
wid=$(xdotool search --name "NeMF Studio" | head -1)
xdotool windowfocus --sync "$wid"; sleep 0.3
xdotool key Home; sleep 0.3; xdotool key i
sleep 2.5
xdotool mousemove 678 756 click 1; sleep 0.5
xdotool windowfocus --sync "$wid"; sleep 0.3
python3 tests/status_probe.py 2 878 30 22 xdotool key i
grep -i panic "$out/studio.log" | head -3
kill $pid 2>/dev/null
