# Adds an export-style deviation colour map (red +1 mm, white 0, blue -1 mm) to the
# template hand PLY (binary, double xyz, faces uchar+int*3): a stand-in deviation.ply
# of the main job's fitted hand (33 069 vertices, 66 134 faces), for measuring the viewer:
#   python3 tests/web/browser/stand_in_deviation.py build/data/template/template.ply deviation.ply
import math, struct, sys
src, dst = sys.argv[1], sys.argv[2]
data = open(src, 'rb').read()
end = data.index(b'end_header\n') + len(b'end_header\n')
header = data[:end].decode()
nv = int(header.split('element vertex ')[1].split()[0]); nf = int(header.split('element face ')[1].split()[0])
verts = struct.unpack_from('<%dd' % (3 * nv), data, end)
faces = data[end + 24 * nv:]
assert len(faces) == 13 * nf
out = bytearray(('ply\nformat binary_little_endian 1.0\ncomment stand-in deviation map\nelement vertex %d\n'
                 'property double x\nproperty double y\nproperty double z\nproperty uchar red\nproperty uchar green\n'
                 'property uchar blue\nelement face %d\nproperty list uchar int vertex_indices\nend_header\n' % (nv, nf)).encode())
for i in range(nv):
    x, y, z = verts[3 * i:3 * i + 3]
    t = max(-1.0, min(1.0, 1.2 * math.sin(x / 15.0) * math.cos(y / 20.0)))
    fade = int(255 * (1 - abs(t)))
    rgb = (255, fade, fade) if t >= 0 else (fade, fade, 255)
    out += struct.pack('<3d3B', x, y, z, *rgb)
out += faces
open(dst, 'wb').write(out)
print(nv, 'vertices', nf, 'faces', len(out), 'bytes')
