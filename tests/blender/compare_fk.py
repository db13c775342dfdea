# Our FK of an FBX (nemf fk --json) against Blender's import of it.
import json, subprocess, sys
fbx, ref = sys.argv[1:3]
extra = sys.argv[3:]
ours = json.loads(subprocess.run(["target/release/nemf", "fk", fbx, "--json"] + extra, capture_output=True, check=True).stdout)
b = json.load(open(ref))
names = ours["names"]
common = [n for n in names if n in b["frames"][0]]
nf = min(len(ours["positions"]), len(b["frames"]))
# Blender: metres, Z up (x, y, z) -> ours Y up: (x, z, -y); scale fitted by least squares.
import math
pairs = []
for f in range(nf):
    for n in common:
        j = names.index(n)
        p = ours["positions"][f][j]
        q = b["frames"][f][n]
        pairs.append((p, (q[0], q[2], -q[1])))
num = sum(a[0]*c[0]+a[1]*c[1]+a[2]*c[2] for a, c in pairs)
den = sum(a[0]**2+a[1]**2+a[2]**2 for a, c in pairs)
s = num / den
err = max(math.dist([x*s for x in a], c) for a, c in pairs)
ys = [b["frames"][0][n][2] for n in common]
height = max(ys) - min(ys)
print(json.dumps({"frames_ours": len(ours["positions"]), "frames_blender": len(b["frames"]), "joints_ours": len(names), "joints_compared": len(common), "unit_scale": s, "max_err_m": err, "height_m": height, "max_err_pct_height": 100*err/height}))
