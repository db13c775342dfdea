# Renders a skinned .glb's mesh (point splats, 3/4 view) at given frames, to check an export onto a user's character deforms it as it should: python3 skin_render.py IN.glb OUT.ppm 0,20,40 (a check, not part of the studio)
import json, struct, sys, math
def load(path):
    b = open(path, 'rb').read()
    jl = struct.unpack('<I', b[12:16])[0]
    j = json.loads(b[20:20+jl])
    off = 20 + jl
    bl = struct.unpack('<I', b[off:off+4])[0]
    return j, b[off+8:off+8+bl]
CT = {5126: ('f', 4), 5123: ('H', 2), 5121: ('B', 1), 5125: ('I', 4)}
NC = {'SCALAR': 1, 'VEC2': 2, 'VEC3': 3, 'VEC4': 4, 'MAT4': 16}
def acc(j, bin, i):
    a = j['accessors'][i]; v = j['bufferViews'][a['bufferView']]
    fmt, sz = CT[a['componentType']]; n = NC[a['type']]
    stride = v.get('byteStride', sz * n); base = v.get('byteOffset', 0) + a.get('byteOffset', 0)
    out = []
    for k in range(a['count']):
        vals = struct.unpack_from('<' + fmt * n, bin, base + k * stride)
        if a.get('normalized'):
            m = {5121: 255.0, 5123: 65535.0}[a['componentType']]; vals = tuple(x / m for x in vals)
        out.append(vals)
    return out
def qmat(q):
    x, y, z, w = q
    return [[1-2*(y*y+z*z), 2*(x*y-z*w), 2*(x*z+y*w)], [2*(x*y+z*w), 1-2*(x*x+z*z), 2*(y*z-x*w)], [2*(x*z-y*w), 2*(y*z+x*w), 1-2*(x*x+y*y)]]
def trs(t, r, s):
    R = qmat(r)
    return [[R[i][0]*s[0], R[i][1]*s[1], R[i][2]*s[2], t[i]] for i in range(3)] + [[0, 0, 0, 1]]
def mul(a, b):
    return [[sum(a[i][k]*b[k][j] for k in range(4)) for j in range(4)] for i in range(4)]
def render(path, frames, out, size=260):
    j, bin = load(path)
    nodes = j['nodes']; anim = j.get('animations', [{}])[0]
    tracks = {}
    for ch in anim.get('channels', []):
        s = anim['samplers'][ch['sampler']]
        tracks[(ch['target']['node'], ch['target']['path'])] = acc(j, bin, s['output'])
    parent = {}
    for i, n in enumerate(nodes):
        for c in n.get('children', []): parent[c] = i
    skin = j['skins'][0]; joints = skin['joints']; ibm = acc(j, bin, skin['inverseBindMatrices'])
    ibm = [[[m[c*4+r] for c in range(4)] for r in range(4)] for m in ibm]
    prims = []
    for n in nodes:
        if 'mesh' in n and 'skin' in n:
            for p in j['meshes'][n['mesh']]['primitives']:
                at = p['attributes']
                pos = acc(j, bin, at['POSITION']); jo = acc(j, bin, at['JOINTS_0']); we = acc(j, bin, at['WEIGHTS_0'])
                step = max(1, len(pos) // 6000)
                prims.append([(pos[k], jo[k], we[k]) for k in range(0, len(pos), step)])
    pts_all = []
    for f in frames:
        world = {}
        def W(i):
            if i in world: return world[i]
            n = nodes[i]
            t = list(n.get('translation', [0, 0, 0])); r = list(n.get('rotation', [0, 0, 0, 1])); s = list(n.get('scale', [1, 1, 1]))
            if (i, 'translation') in tracks: t = tracks[(i, 'translation')][min(f, len(tracks[(i, 'translation')])-1)]
            if (i, 'rotation') in tracks: r = tracks[(i, 'rotation')][min(f, len(tracks[(i, 'rotation')])-1)]
            m = trs(t, r, s)
            if i in parent: m = mul(W(parent[i]), m)
            world[i] = m; return m
        jm = [mul(W(jn), ibm[k]) for k, jn in enumerate(joints)]
        pts = []
        for prim in prims:
            for p, jo, we in prim:
                x = y = z = 0.0
                for k in range(4):
                    w = we[k]
                    if w == 0: continue
                    m = jm[jo[k]]
                    x += w * (m[0][0]*p[0] + m[0][1]*p[1] + m[0][2]*p[2] + m[0][3])
                    y += w * (m[1][0]*p[0] + m[1][1]*p[1] + m[1][2]*p[2] + m[1][3])
                    z += w * (m[2][0]*p[0] + m[2][1]*p[1] + m[2][2]*p[2] + m[2][3])
                pts.append((x, y, z))
        pts_all.append(pts)
    W_, H = size * len(frames), size
    img = bytearray([40, 44, 52] * W_ * H)
    for fi, pts in enumerate(pts_all):
        cx = sum(p[0] for p in pts) / len(pts); cz = sum(p[2] for p in pts) / len(pts)
        for x, y, z in pts:
            # a 3/4 view: turn 35 degrees about y around the figure's centre
            u = (x - cx) * math.cos(0.6) + (z - cz) * math.sin(0.6)
            px = int(fi * size + size / 2 + u * size * 0.5); py = int(H - 8 - y * size * 0.5)
            shade = 120 + int(100 * max(-1, min(1, ((z - cz) * math.cos(0.6) - (x - cx) * math.sin(0.6)))))
            for dx in (0, 1):
                for dy in (0, 1):
                    if 0 <= px+dx < W_ and 0 <= py+dy < H:
                        k = ((py+dy) * W_ + px+dx) * 3; img[k:k+3] = bytes([shade, shade, min(255, shade + 40)])
    open(out, 'wb').write(b'P6 %d %d 255\n' % (W_, H) + bytes(img))
frames = [int(x) for x in sys.argv[3].split(',')]
render(sys.argv[1], frames, sys.argv[2])
