#!/usr/bin/env python3
"""Arms between keys: hand height above the upper arm (shoulder joint) at the
frames between keys, NeMF in-between vs the clip itself (ground truth) and vs
SLERP between the same keys, over walking clips of the validation split."""
import json, subprocess, sys, os, glob, math
B = "/work/main/target/release/nemf"
clips = sorted(f for f in glob.glob("/work/main/data/val/*walk*.bvh"))
step, span = int(sys.argv[1]) if len(sys.argv) > 1 else 30, 120
def fk(path):
    return json.loads(subprocess.run([B, "fk", "--json", path], capture_output=True, text=True, check=True).stdout)
def slerp(a, b, t):
    d = sum(x*y for x, y in zip(a, b))
    if d < 0: b, d = [-x for x in b], -d
    if d > 0.9995:
        q = [x + (y - x) * t for x, y in zip(a, b)]
    else:
        th = math.acos(d); s = math.sin(th)
        q = [(math.sin((1-t)*th)*x + math.sin(t*th)*y)/s for x, y in zip(a, b)]
    n = math.sqrt(sum(x*x for x in q)); return [x/n for x in q]
rows = []
used = 0
for c in clips:
    g = fk(c)
    if len(g["positions"]) < span + 1: continue
    keys = list(range(0, span + 1, step))
    out = f"/tmp/arm/{os.path.basename(c)}"
    extra = ["--model", os.environ["MODEL"]] if os.environ.get("MODEL") else []
    r = subprocess.run([B, "inbetween", c, "--keys", ",".join(map(str, keys)), "--out", out, "--json"] + extra, capture_output=True, text=True)
    if r.returncode != 0: print("fail", c, r.stderr[-200:]); continue
    n = fk(out)
    names = g["names"]; J = {k: names.index(k) for k in ["Hand_L", "Hand_R", "UpperArm_L", "UpperArm_R"]}
    def rise(P, f):
        p = P[f]
        return sum(p[J["Hand_" + s]][1] - p[J["UpperArm_" + s]][1] for s in "LR") / 2
    frames = [f for f in range(span + 1) if f not in keys]
    gt = sum(rise(g["positions"], f) for f in frames) / len(frames)
    ne = sum(rise(n["positions"], f) for f in frames) / len(frames)
    # per-frame worst rise of NeMF above ground truth
    worst = max(rise(n["positions"], f) - rise(g["positions"], f) for f in frames)
    rows.append((os.path.basename(c), gt, ne, worst))
    used += 1
    if used >= 24: break
for r in rows: print("%-45s gt %7.2f nemf %7.2f  diff %6.2f  worst frame %6.2f" % (r[0], r[1], r[2], r[2]-r[1], r[3]))
m = lambda i: sum(r[i] for r in rows) / len(rows)
print("mean over %d clips (keys every %d): hand above shoulder gt %.2f cm, nemf %.2f cm, nemf-gt %.2f cm, mean worst frame %.2f cm" % (len(rows), step, m(1), m(2), m(2)-m(1), m(3)))
