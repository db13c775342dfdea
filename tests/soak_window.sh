#!/usr/bin/env bash
# Random input in the real studio window under Xvfb, resident memory
# sampled every 10 s (SECONDS_TOTAL, default 300; CLIP: the clip opened).
# Needs xvfb, xdotool and imagemagick; run from the repository root after
# `cargo build --release`:  tests/soak_window.sh [SECONDS_TOTAL] [CLIP]
# Prints the samples ("seconds,rss_kb"), whether the studio is alive at the
# end and whether it still repaints (two screenshots a second apart while
# playing differ).
set -u
secs="${1:-300}"
clip="${2:-}"
out="$(mktemp -d)"
export DISPLAY="${DISPLAY:-:99}" XDG_RUNTIME_DIR="${XDG_RUNTIME_DIR:-$out}"
pgrep -x Xvfb >/dev/null || { Xvfb "$DISPLAY" -screen 0 1280x800x24 >/dev/null 2>&1 & sleep 2; }
NEMF_STUDIO_HOME="$out/home" ./target/release/nemf studio $clip >"$out/studio.log" 2>&1 &
pid=$!
sleep 15
# Keys reach the window only while it has the focus (no window manager under Xvfb).
wid=$(xdotool search --sync --name "NeMF Studio" | head -1)
focus() { xdotool windowfocus --sync "$wid" 2>/dev/null || true; }
focus
start=$(date +%s); next=0
keys=(i i i x space Left Right Home End ctrl+z ctrl+z ctrl+shift+z i g r f)
while [ $(( $(date +%s) - start )) -lt "$secs" ]; do
  kill -0 $pid 2>/dev/null || { echo "died after $(( $(date +%s) - start )) s"; break; }
  t=$(( $(date +%s) - start ))
  if [ $t -ge $next ]; then echo "$t,$(ps -o rss= -p $pid | tr -d ' ')"; next=$((next + 10)); fi
  case $((RANDOM % 10)) in
    0|1|2) focus; xdotool key "${keys[$((RANDOM % ${#keys[@]}))]}" ;;
    3) xdotool mousemove $((250 + RANDOM % 600)) $((100 + RANDOM % 450)) mousedown 1 mousemove_relative -- $((RANDOM % 80 - 40)) $((RANDOM % 80 - 40)) mouseup 1 ;;
    4) xdotool mousemove $((110 + RANDOM % 1150)) $((700 + RANDOM % 60)) click 1 ;;
    5) xdotool mousemove $((110 + RANDOM % 1150)) 692 click 1 ;;
    6) xs=(985 1058 1148 1218); xdotool mousemove "${xs[$((RANDOM % 4))]}" 37 click 1 ;;
    7) xdotool mousemove $((960 + RANDOM % 300)) $((60 + RANDOM % 200)) click 1 ;;
    8) xdotool mousemove $((250 + RANDOM % 600)) $((100 + RANDOM % 450)) click --repeat 1 4 ;;
    9) xdotool key Escape ;;
  esac
  sleep 0.$((RANDOM % 3 + 1))
done
echo "$(( $(date +%s) - start )),$(ps -o rss= -p $pid | tr -d ' ')"
echo "alive: $(kill -0 $pid 2>/dev/null && echo yes || echo no)"
# The Play/Pause button toggles: try both states, one of them plays.
xdotool key Escape
for try in 1 2; do
  xdotool mousemove 93 672 click 1; sleep 1
  import -window root "$out/a.png"; sleep 1; import -window root "$out/b.png"
  d=$(compare -metric AE "$out/a.png" "$out/b.png" null: 2>&1)
  [ "${d%% *}" != 0 ] && break
done
echo "repainting: $d pixels differ a second apart while playing"
grep -i panic "$out/studio.log" | head -3
kill $pid 2>/dev/null
