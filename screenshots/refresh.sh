#!/usr/bin/env bash
# Refreshes the studio screenshots in screenshots/ from the running app
# under Xvfb (real window, wgpu on Mesa's lavapipe). Needs:
#   apt-get install xvfb xdotool imagemagick mesa-vulkan-drivers
# Usage: screenshots/refresh.sh   (from the repository root)
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release
BIN=target/release/nemf
TMP=$(mktemp -d)
export DISPLAY=:97 XDG_RUNTIME_DIR="$TMP" NEMF_STUDIO_HOME="$TMP/home"
Xvfb :97 -screen 0 1440x900x24 >/dev/null 2>&1 &
XVFB=$!
trap 'kill $APP $XVFB 2>/dev/null || true; rm -rf "$TMP"' EXIT
sleep 1
shot() { sleep "$2"; import -window root "screenshots/$1.png"; echo "wrote screenshots/$1.png"; }

# 1. First start: a motion sampled from the shipped model plays.
$BIN & APP=$!
shot studio_first_start 8
kill $APP; wait $APP 2>/dev/null || true
rm -rf "$NEMF_STUDIO_HOME"

# 2. A clip with two keys: the prior fills the gap (keys 0 and 60).
$BIN sample --out "$TMP/clip.bvh" --frames 150 --fps 30 --seed 3 >/dev/null
$BIN studio "$TMP/clip.bvh" & APP=$!
WID=$(xdotool search --sync --name "NeMF Studio" | head -1)
sleep 4
xdotool windowfocus --sync "$WID" key space Home i
xdotool key --delay 15 --repeat 60 Right
xdotool key i
xdotool mousemove --window "$WID" 1307 37 click 1   # Optimisation tab
shot studio_inbetween 12

# 3. Re-navigation: draw a curve on the trajectory canvas.
xdotool mousemove --window "$WID" 1218 37 click 1   # Trajectory tab
sleep 1
xdotool mousemove --window "$WID" 1170 380 mousedown 1
for i in $(seq 0 30); do
  x=$((1170 + i * 7)); y=$((380 - (i * i) / 5))
  xdotool mousemove --window "$WID" "$x" "$y"; sleep 0.03
done
xdotool mouseup 1
shot studio_renavigate 14
