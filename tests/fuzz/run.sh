#!/usr/bin/env bash
# Fuzzes each target for SECONDS (default 600) with libFuzzer, growing
# tests/fuzz/corpus/<target>, then minimises the corpus; appends what each
# run did (executions, coverage, crashes) to tests/fuzz/runs.csv so the
# totals add up across sessions. Needs the nightly toolchain and cargo-fuzz:
#   rustup toolchain install nightly && cargo install cargo-fuzz
#   [RUNS=N] tests/fuzz/run.sh [SECONDS] [TARGET...]   (stops at N executions or SECONDS)
set -uo pipefail
cd "$(dirname "$0")/../.."
secs="${1:-600}"; shift || true
targets=("$@")
[ ${#targets[@]} -eq 0 ] && targets=(bvh gltf fbx project model_meta weights renav_path joint_map)
dict_for() { case "$1" in bvh) echo tests/fuzz/bvh.dict ;; fbx) echo tests/fuzz/fbx.dict ;; *) echo tests/fuzz/json.dict ;; esac; }
mkdir -p tests/fuzz/logs
# Build once (NO_BUILD=1 reuses the binaries while the sources change).
# The Rust code runs without a sanitizer (its bugs panic); ufbx's C code
# (the FBX reader) is compiled with AddressSanitizer, which then needs the
# Rust side instrumented too, so the fbx target is built apart with -s address.
if [ -z "${NO_BUILD:-}" ]; then
  cargo +nightly fuzz build --fuzz-dir tests/fuzz -s none -a || exit 1
  CFLAGS="-fsanitize=address -fno-omit-frame-pointer -g" cargo +nightly fuzz build --fuzz-dir tests/fuzz -s address -a fbx || exit 1
fi
bin=tests/fuzz/target/x86_64-unknown-linux-gnu/release
for t in "${targets[@]}"; do
  log="tests/fuzz/logs/$t.log"
  mkdir -p "tests/fuzz/corpus/$t" "tests/fuzz/artifacts/$t"
  "$bin/$t" "tests/fuzz/corpus/$t" \
    -dict="$(dict_for "$t")" -rss_limit_mb=2048 -malloc_limit_mb=2048 -timeout=1 \
    -max_total_time="$secs" ${RUNS:+-runs=$RUNS} -print_final_stats=1 -artifact_prefix="tests/fuzz/artifacts/$t/" >"$log" 2>&1
  rc=$?
  execs=$(grep -o 'stat::number_of_executed_units: *[0-9]*' "$log" | tail -1 | grep -o '[0-9]*$')
  cov=$(grep -oE '(#[0-9]+).*cov: [0-9]+' "$log" | tail -1 | grep -oE 'cov: [0-9]+' | grep -oE '[0-9]+')
  crashes=$(ls "tests/fuzz/artifacts/$t" 2>/dev/null | wc -l)
  echo "$(date -u +%F),$t,$secs,${execs:-0},${cov:-0},$crashes,$rc" >> tests/fuzz/runs.csv
  echo "$t: rc $rc, ${execs:-?} executions, coverage ${cov:-?}, $crashes artifacts"
done
