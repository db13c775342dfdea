# Constraints on validation walks: contacts at the ground truth's stances,
# a hand pinned 25 cm above where the unpinned result has it, a partial key.
import json, subprocess, sys, os, math
N = "target/release/nemf"
def fk(p):
    return json.loads(subprocess.run([N, "fk", p, "--json"], capture_output=True, check=True).stdout)
def run(args):
    r = subprocess.run([N] + args + ["--json"], capture_output=True, text=True)
    if r.returncode: print(r.stderr); sys.exit(1)
    return json.loads(r.stdout)["solutions"][0]
clips = sys.argv[1:]
for clip in clips:
    g = fk(clip); names = g["names"]; P = g["positions"]; n = min(len(P), 121)
    keys = [0, 60, 120]
    contacts = []
    for foot in ["Foot_L", "Foot_R"]:
        j = names.index(foot)
        hs = [P[f][j][1] for f in range(n)]
        lo = min(hs)
        sp = [math.dist(P[min(f+1,n-1)][j], P[f][j]) for f in range(n)]
        st = [hs[f] < lo + 3 and sp[f] < 1.0 for f in range(n)]
        f = 0
        while f < n:
            if st[f]:
                s = f
                while f < n and st[f]: f += 1
                if f - s >= 6: contacts.append({"joint": foot, "from": s + 1, "to": f - 2})
            else: f += 1
    base = dict(keys=[{"frame": k} for k in keys])
    json.dump(base, open("/tmp/cons/base.json", "w"))
    run(["inbetween", clip, "--constraints", "/tmp/cons/base.json", "--out", "/tmp/cons/base.bvh"])
    b = fk("/tmp/cons/base.bvh"); hj = names.index("Hand_R")
    pin = [[p + (25 if i == 1 else 0) for i, p in enumerate(b["positions"][f][hj])] for f in range(75, 95)]
    c = dict(keys=[{"frame": 0}, {"frame": 60, "joints": ["Hand_R"]}, {"frame": 120}],
             pins=[{"joint": "Hand_R", "from": 75, "to": 94, "path": pin}], contacts=contacts)
    json.dump(c, open("/tmp/cons/c.json", "w"))
    s = run(["inbetween", clip, "--constraints", "/tmp/cons/c.json", "--out", "/tmp/cons/c.bvh"])
    o = fk("/tmp/cons/c.bvh")
    own = max(math.dist(P[f+1][hj], P[f][hj]) for f in range(n-1))
    peak = max(math.dist(o["positions"][f+1][hj], o["positions"][f][hj]) for f in range(55, 105))
    drifts = []
    for c_ in contacts:
        j = names.index(c_["joint"]); a = o["positions"][c_["from"]][j]
        drifts.append((c_["joint"], c_["from"], c_["to"], round(max(math.dist(o["positions"][f][j], a) for f in range(c_["from"], c_["to"] + 1)), 2)))
    def bvh_rows(path):
        t = open(path).read().split("MOTION")[1].strip().splitlines()
        return [list(map(float, l.split())) for l in t[2:]]
    src, out = bvh_rows(clip), bvh_rows("/tmp/cons/c.bvh")
    full_key = max(abs(a - b) for k in (0, 120) for a, b in zip(src[k], out[k]))
    print(drifts, "full keys: largest channel difference", round(full_key, 5))
    print(json.dumps({"clip": os.path.basename(clip), "contacts": len(contacts), "contact_drift_cm": round(s["contact_drift_cm"], 3), "pin_err_cm": round(s["pin_err_cm"], 3),
                      "hand_peak_cm_per_frame": round(peak, 2), "clip_own_peak": round(own, 2), "key_err_deg": s["key_err_deg"], "key_err_root": s["key_err_root"]}))
