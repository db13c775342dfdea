#!/usr/bin/env bash
# One speed batch for docs/results.md: JAX's reference, `bench tto` and
# `bench renav` twice each, and process start to exit of `nemf inbetween`
# (4 walks) and `nemf renavigate` (3 walks along a quarter circle of radius
# 100), on the AVX2 path (NEMF_SIMD=avx2) and the default; JAX before and
# after, as it runs here and held to AVX2 (`--isa avx2`, the reference for
# the AVX2 path on a machine with AVX-512). Needs `data/val` (README) and jax (`pip install jax`); run from the
# repository root after `cargo build --release`, with nothing else running
# (NEMF_BIN=PATH times another build of the binary).
set -u
B=${NEMF_BIN:-target/release/nemf}
arc="$(mktemp --suffix .json)"
python3 -c "import json, math; json.dump([[100 - 100 * math.cos(t * math.pi / 40), 100 * math.sin(t * math.pi / 40)] for t in range(21)], open('$arc', 'w'))"
jax() { for isa in native avx2; do
  if [ $isa = avx2 ]; then A=(--isa avx2); else A=(); fi
  echo "== jax $isa"; python3 screenshots/jax_decoder_bench.py "${A[@]}" 2>&1 | tail -1
done; }
jax
for simd in avx2 default; do
  if [ $simd = default ]; then E=(); else E=(NEMF_SIMD=avx2); fi
  for _ in 1 2; do echo "== tto $simd"; env "${E[@]}" $B bench tto --json; done
  for _ in 1 2; do echo "== renav $simd"; env "${E[@]}" $B bench renav --json; done
  for c in dataset-2_walk_active_013 dataset-2_walk_normal_003 dataset-2_walk_feminine_009 dataset-2_walk_youthful_011; do
    s=$(date +%s.%N); env "${E[@]}" $B inbetween data/val/$c.bvh --keys 0,20,40,60,80,100,120 --alternatives 3 --out /tmp/speed_batch_ib.bvh >/dev/null; e=$(date +%s.%N)
    echo "== inbetween $simd $c $(echo "$e - $s" | bc) s"
  done
  for c in dataset-2_walk_exhausted_007 dataset-2_walk_normal_003 dataset-2_walk_youthful_011; do
    s=$(date +%s.%N); env "${E[@]}" $B renavigate data/val/$c.bvh --path "$arc" --out /tmp/speed_batch_rn.bvh >/dev/null; e=$(date +%s.%N)
    echo "== renavigate $simd $c $(echo "$e - $s" | bc) s"
  done
done
jax
