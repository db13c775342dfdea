#!/usr/bin/env python3
"""Random byte mutations of a BVH and of a .glb through the real CLI
(`nemf info FILE`): every run must exit 0 or 2, print no panic, and at most
one `error:` line. Usage: tests/fuzz/mutate_cli.py NEMF_BINARY N [SEED]"""
import os, random, subprocess, sys, tempfile

nemf, n = sys.argv[1], int(sys.argv[2])
rng = random.Random(int(sys.argv[3]) if len(sys.argv) > 3 else 1)
here = os.path.dirname(os.path.abspath(__file__))
seeds = {"bvh": os.path.join(here, "corpus/bvh/seed-humanoid.bvh"), "glb": os.path.join(here, "corpus/gltf/seed-humanoid.glb")}
tokens = [b"{", b"}", b"\n", b" ", b"-", b"1e38", b"nan", b"999999999", b"\x00", b"\xff", b"\xe2\x82\x8a", b"JOINT", b"CHANNELS 6"]

def mutate(data: bytes) -> bytes:
    b = bytearray(data)
    for _ in range(rng.randint(1, 8)):
        op = rng.randrange(5)
        i = rng.randrange(max(1, len(b)))
        if op == 0 and b:
            b[i] = rng.randrange(256)
        elif op == 1:
            del b[i:i + rng.randint(1, 64)]
        elif op == 2:
            b[i:i] = rng.choice(tokens)
        elif op == 3 and b:
            j = rng.randrange(len(b))
            b[i:i] = b[j:j + rng.randint(1, 32)]
        else:
            k = rng.randrange(max(1, len(b) - 4))
            b[k:k + 4] = rng.randrange(2**32).to_bytes(4, "little")
    return bytes(b)

bad = 0
counts = {}
with tempfile.TemporaryDirectory() as d:
    for ext, seed in seeds.items():
        data = open(seed, "rb").read()
        for k in range(n):
            p = os.path.join(d, f"m{k}.{ext}")
            open(p, "wb").write(mutate(data))
            r = subprocess.run([nemf, "info", p], capture_output=True, timeout=20)
            counts[(ext, r.returncode)] = counts.get((ext, r.returncode), 0) + 1
            err = r.stderr.decode(errors="replace")
            lines = [l for l in err.split("\n") if l.strip()]
            if any(ord(c) < 32 and c not in "\n\t" for c in err):
                lines.append("raw control character")
            if r.returncode not in (0, 2) or "panicked" in err or len(lines) > 1 + err.count("warning:"):
                bad += 1
                keep = os.path.join(here, f"cli-failure-{ext}-{k}.{ext}")
                os.replace(p, keep)
                print(f"{ext} #{k}: exit {r.returncode}: {err[:300]!r} (kept as {keep})")
for (ext, rc), c in sorted(counts.items()):
    print(f"{ext}: exit {rc}: {c}")
print(f"{bad} bad runs")
sys.exit(1 if bad else 0)
