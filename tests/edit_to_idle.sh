#!/usr/bin/env bash
# The real window: how long from pressing I on a second key to the status
# bar's "idle" (all answers in). Needs xvfb, xdotool, imagemagick and bc;
# run from the repository root after `cargo build --release`:
#   tests/edit_to_idle.sh CLIP [ENV=VALUE ...]     e.g. NEMF_SIMD=avx2
# Keys: frame 0, then the frame under a fixed spot of the ruler (x = 678 in
# the default 1440×900 window: frame 120 of a 280-frame clip). The status
# bar's first word is polled by screen grabs (~0.1 s apart, so the time is
# up to ~0.1 s late). Prints "seconds=…".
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
grab() { import -window root -crop 30x22+2+878 "$1"; }
grab "$out/idle.png"
xdotool key i
start=$(date +%s.%N); busy=0
for _ in $(seq 1 400); do
  grab "$out/now.png"
  d=$(compare -metric AE "$out/idle.png" "$out/now.png" null: 2>&1 | cut -d' ' -f1)
  if [ "$d" != 0 ]; then busy=1; elif [ $busy = 1 ]; then break; fi
done
end=$(date +%s.%N)
[ $busy = 1 ] || echo "the status bar never left idle: no solve seen"
echo "seconds=$(echo "$end - $start" | bc)"
grep -i panic "$out/studio.log" | head -3
kill $pid 2>/dev/null
