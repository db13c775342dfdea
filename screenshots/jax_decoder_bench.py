#!/usr/bin/env python3
"""JAX-CPU timing of the shipped NeMF decoder, for a side-by-side with
`nemf bench tto` (issue 12). Same network and weights (assets/nemf.safetensors),
same batch (one code): a test-time-optimisation step at the 7 key times of a
128-frame window with keys every 20 frames (decoder forward + backward with
respect to z, a squared-error energy on its output, Adam), 600 of them; the
128-frame forward + backward of the root stage and re-navigation; a
2400-frame decode. Forward kinematics and the key terms are not in the JAX
step (the Rust step has them). Run: python3 screenshots/jax_decoder_bench.py
[--isa avx2] [WEIGHTS]

`--isa avx2` makes JAX run as it would on a CPU without AVX-512, for a fair
side-by-side with `NEMF_SIMD=avx2` on a machine that has it: XLA's own code
is generated for AVX2 (`--xla_cpu_max_isa=AVX2`), oneDNN is capped the same
way, and the AVX-512 and AMX entries of the `cpuinfo` table that YNNPACK and
XNNPACK choose their kernels by (jaxlib's copy of pytorch/cpuinfo) are
cleared before anything is compiled, so their AVX2 + FMA kernels run. The
table is found through jaxlib's symbol table; the script refuses to run if
the symbols are missing or the table does not match /proc/cpuinfo."""
import json, os, struct, subprocess, time, sys

args = sys.argv[1:]
isa = "native"
if args[:1] == ["--isa"]:
    isa, args = args[1], args[2:]
    if isa != "avx2":
        sys.exit(f"--isa: only avx2 is supported, not {isa!r}")
    os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "") + " --xla_cpu_max_isa=AVX2").strip()
    os.environ["ONEDNN_MAX_CPU_ISA"] = "AVX2"

import numpy as np
import jax, jax.numpy as jnp


def cap_cpuinfo_at_avx2():
    """Clear AVX-512 and AMX in jaxlib's cpuinfo table (x86-64 layout of
    `struct cpuinfo_x86_isa`: avx2 at byte 0x1c, avx512f at 0x1d, through
    amx_fp16 at 0x34), after initialising it and before any kernel choice."""
    import ctypes, jaxlib
    lib = None
    for root, _, files in os.walk(os.path.dirname(jaxlib.__file__)):
        if "libjax_common.so" in files:
            lib = os.path.join(root, "libjax_common.so")
    if lib is None:
        sys.exit("--isa avx2: libjax_common.so not found in jaxlib")
    syms = {}
    for line in subprocess.run(["nm", lib], capture_output=True, text=True).stdout.splitlines():
        f = line.split()
        if len(f) == 3 and f[2] in ("cpuinfo_initialize", "cpuinfo_isa"):
            syms[f[2]] = int(f[0], 16)
    if len(syms) != 2:
        sys.exit(f"--isa avx2: {lib} lacks cpuinfo_initialize / cpuinfo_isa")
    jax.devices()  # loads the library
    base = None
    for line in open("/proc/self/maps"):
        f = line.split()
        if f[-1].endswith("libjax_common.so") and int(f[2], 16) == 0:
            base = int(f[0].split("-")[0], 16)
            break
    if base is None or not ctypes.CFUNCTYPE(ctypes.c_bool)(base + syms["cpuinfo_initialize"])():
        sys.exit("--isa avx2: could not initialise jaxlib's cpuinfo")
    table = (ctypes.c_uint8 * 0x35).from_address(base + syms["cpuinfo_isa"])
    flags = open("/proc/cpuinfo").read().split("\nflags", 1)[1].split("\n", 1)[0].split()
    expect = {0x18: "fma", 0x1c: "avx2", 0x1d: "avx512f", 0x22: "avx512bw", 0x23: "avx512vl"}
    for at, name in expect.items():
        if table[at] != (name in flags):
            sys.exit(f"--isa avx2: jaxlib's cpuinfo table does not have the expected layout ({name} at {at:#x})")
    if not table[0x1c]:
        sys.exit("--isa avx2: this CPU has no AVX2")
    for at in range(0x1d, 0x35):
        table[at] = 0


if isa == "avx2":
    cap_cpuinfo_at_avx2()

path = args[0] if args else "assets/nemf.safetensors"
raw = open(path, "rb").read()
n = struct.unpack("<Q", raw[:8])[0]
head = json.loads(raw[8:8 + n])
W = {}
for k, v in head.items():
    if k == "__metadata__" or not k.startswith("dec."):
        continue
    a, b = v["data_offsets"]
    dt = {"F16": np.float16, "F32": np.float32}[v["dtype"]]
    W[k[4:]] = jnp.asarray(np.frombuffer(raw[8 + n + a:8 + n + b], dtype=dt).reshape(v["shape"]).astype(np.float32))
cfg = json.load(open(path.replace(".safetensors", ".json")))["config"]
L, G, F = cfg["local_layers"], cfg["global_layers"], cfg["pe_freqs"]

def pe(t):
    t = t[:, None]
    parts = [t]
    for k in range(F):
        s = t * (np.pi * 2 ** k)
        parts += [jnp.sin(s), jnp.cos(s)]
    return jnp.concatenate(parts, -1)

def layer(name, h, p, z):
    a = p @ W[name + ".wpe.weight"].T + z @ W[name + ".wz.weight"].T + W[name + ".wz.bias"]
    if h is not None:
        a = a + h @ W[name + ".wh.weight"].T
    m = a.mean(-1, keepdims=True)
    v = ((a - m) ** 2).mean(-1, keepdims=True)
    return jax.nn.relu((a - m) / jnp.sqrt(v + 1e-5) * W[name + ".ln.weight"] + W[name + ".ln.bias"])

def decode(t, zl, zg):
    p = pe(t)
    h = None
    for i in range(L):
        h = layer(f"local{i}", h, p, zl)
    local = h @ W["local_out.weight"].T + W["local_out.bias"]
    g, zlg = h, jnp.concatenate([zl, zg], -1)
    for i in range(G):
        g = layer(f"global{i}", g, p, zlg)
    return jnp.concatenate([local, g @ W["global_out.weight"].T + W["global_out.bias"]], -1)

keys = jnp.asarray(np.arange(0, 121, 20) / 127.0, dtype=jnp.float32)
target = decode(keys, jnp.zeros((1, cfg["z_local"])), jnp.zeros((1, cfg["z_global"]))) + 0.1

def energy(z):
    return ((decode(keys, z[0], z[1]) - target) ** 2).mean()

@jax.jit
def step(z, m, v, i):
    e, g = jax.value_and_grad(energy)(z)
    m = jax.tree.map(lambda m, g: 0.9 * m + 0.1 * g, m, g)
    v = jax.tree.map(lambda v, g: 0.999 * v + 0.001 * g * g, v, g)
    c1, c2 = 1 - 0.9 ** i, 1 - 0.999 ** i
    z = jax.tree.map(lambda z, m, v: z - 0.1 * (m / c1) / (jnp.sqrt(v / c2) + 1e-8), z, m, v)
    return z, m, v, e

z0 = (jnp.full((1, cfg["z_local"]), 0.1), jnp.full((1, cfg["z_global"]), 0.1))
zeros = jax.tree.map(jnp.zeros_like, z0)

def timeit(f, reps=10):
    ts = []
    for _ in range(reps):
        t = time.perf_counter(); jax.block_until_ready(f()); ts.append(time.perf_counter() - t)
    return min(ts) * 1e3

# 600 steps dispatched from Python (as an editor streaming every step would), and as one compiled loop.
def tto():
    z, m, v = z0, zeros, zeros
    for i in range(1, 601):
        z, m, v, e = step(z, m, v, float(i))
    return e
tto()
best = timeit(tto, 3)
loop = jax.jit(lambda z: jax.lax.fori_loop(1, 601, lambda i, c: step(c[0], c[1], c[2], i.astype(jnp.float32))[:3], (z, zeros, zeros))[0])
jax.block_until_ready(loop(z0))
best_loop = timeit(lambda: loop(z0), 3)

t128 = jnp.asarray(np.arange(128) / 127.0, dtype=jnp.float32)
w128 = jnp.ones((128, cfg["joints"] * 6 + 6))
fb = jax.jit(jax.grad(lambda z: (decode(t128, z[0], z[1]) * w128).sum()))
jax.block_until_ready(fb(z0))
fb_ms = timeit(lambda: fb(z0))
t2400 = jnp.asarray(np.arange(2400) / 2399.0 * (127 / 127.0), dtype=jnp.float32)
dec = jax.jit(lambda z: decode(t2400, z[0], z[1]))
jax.block_until_ready(dec(z0))
d_ms = timeit(lambda: dec(z0), 5)
print(json.dumps({"jax": jax.__version__, "devices": str(jax.devices()), "isa": isa, "iters_600_ms": best, "iters_600_one_compiled_loop_ms": best_loop,
                  "fwd_bwd_128_frames_ms": fb_ms, "decode_2400_frames_ms": d_ms}))
