#!/usr/bin/env python3
"""Renders OBJ meshes side by side to a PNG, with the standard library only:
flat-shaded faces, z-buffered, with their edges drawn, seen from a fixed
direction. Good enough for a README picture of a remesh.

    python3 render_obj.py input.obj remesh.obj -o picture.png [--size 480] [--yaw 30] [--pitch 15]
"""

import argparse
import math
import struct
import zlib


def read_obj(path):
    verts, faces = [], []
    with open(path) as f:
        for line in f:
            parts = line.split()
            if not parts:
                continue
            if parts[0] == "v":
                verts.append(tuple(float(x) for x in parts[1:4]))
            elif parts[0] == "f":
                idx = []
                for p in parts[1:]:
                    i = int(p.split("/")[0])
                    idx.append(i - 1 if i > 0 else len(verts) + i)
                faces.append(idx)
    return verts, faces


def rotate(verts, yaw, pitch):
    cy, sy = math.cos(math.radians(yaw)), math.sin(math.radians(yaw))
    cp, sp = math.cos(math.radians(pitch)), math.sin(math.radians(pitch))
    out = []
    for x, y, z in verts:
        x, z = cy * x + sy * z, -sy * x + cy * z
        y, z = cp * y - sp * z, sp * y + cp * z
        out.append((x, y, z))
    return out


def render(verts, faces, size, yaw, pitch, color):
    verts = rotate(verts, yaw, pitch)
    xs, ys = [v[0] for v in verts], [v[1] for v in verts]
    cx, cy = (min(xs) + max(xs)) / 2, (min(ys) + max(ys)) / 2
    scale = 0.9 * size / max(max(xs) - min(xs), max(ys) - min(ys), 1e-12)
    screen = [((x - cx) * scale + size / 2, size / 2 - (y - cy) * scale, z) for x, y, z in verts]
    pixels = bytearray(b"\xff" * (size * size * 3))
    depth = [float("inf")] * (size * size)
    light = (0.3, 0.5, -0.8)
    norm = math.sqrt(sum(c * c for c in light))
    light = tuple(c / norm for c in light)
    edges = []
    for face in faces:
        if len(face) < 3:
            continue
        p = [verts[i] for i in face]
        # Newell normal of the polygon.
        nx = ny = nz = 0.0
        for a, b in zip(p, p[1:] + p[:1]):
            nx += (a[1] - b[1]) * (a[2] + b[2])
            ny += (a[2] - b[2]) * (a[0] + b[0])
            nz += (a[0] - b[0]) * (a[1] + b[1])
        n = math.sqrt(nx * nx + ny * ny + nz * nz) or 1.0
        shade = 0.25 + 0.75 * abs((nx * light[0] + ny * light[1] + nz * light[2]) / n)
        rgb = bytes(min(255, int(c * shade)) for c in color)
        s = [screen[i] for i in face]
        for k in range(1, len(s) - 1):  # fan triangulation
            _triangle(pixels, depth, size, s[0], s[k], s[k + 1], rgb)
        edges.extend(zip(s, s[1:] + s[:1]))
    for a, b in edges:
        _line(pixels, depth, size, a, b)
    return pixels


def _triangle(pixels, depth, size, a, b, c, rgb):
    minx, maxx = max(0, int(min(a[0], b[0], c[0]))), min(size - 1, int(max(a[0], b[0], c[0])) + 1)
    miny, maxy = max(0, int(min(a[1], b[1], c[1]))), min(size - 1, int(max(a[1], b[1], c[1])) + 1)
    area = (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])
    if abs(area) < 1e-12:
        return
    for y in range(miny, maxy + 1):
        py = y + 0.5
        for x in range(minx, maxx + 1):
            px = x + 0.5
            w0 = ((b[0] - px) * (c[1] - py) - (b[1] - py) * (c[0] - px)) / area
            w1 = ((c[0] - px) * (a[1] - py) - (c[1] - py) * (a[0] - px)) / area
            w2 = 1 - w0 - w1
            if w0 < 0 or w1 < 0 or w2 < 0:
                continue
            z = w0 * a[2] + w1 * b[2] + w2 * c[2]
            i = y * size + x
            if z < depth[i]:
                depth[i] = z
                pixels[3 * i:3 * i + 3] = rgb


def _line(pixels, depth, size, a, b):
    steps = int(max(abs(b[0] - a[0]), abs(b[1] - a[1]))) + 1
    for k in range(steps + 1):
        t = k / steps
        x, y = int(a[0] + t * (b[0] - a[0])), int(a[1] + t * (b[1] - a[1]))
        z = a[2] + t * (b[2] - a[2])
        if 0 <= x < size and 0 <= y < size:
            i = y * size + x
            if z <= depth[i] + 1e-3 * size:  # visible edges only
                pixels[3 * i:3 * i + 3] = b"\x20\x20\x28"


def write_png(path, width, height, rows):
    raw = b"".join(b"\x00" + bytes(r) for r in rows)

    def chunk(kind, data):
        return (struct.pack(">I", len(data)) + kind + data
                + struct.pack(">I", zlib.crc32(kind + data) & 0xffffffff))
    with open(path, "wb") as f:
        f.write(b"\x89PNG\r\n\x1a\n")
        f.write(chunk(b"IHDR", struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0)))
        f.write(chunk(b"IDAT", zlib.compress(raw, 9)))
        f.write(chunk(b"IEND", b""))


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("meshes", nargs="+", help="OBJ files, drawn left to right")
    ap.add_argument("-o", "--output", required=True)
    ap.add_argument("--size", type=int, default=480, help="pixels per panel")
    ap.add_argument("--yaw", type=float, default=30)
    ap.add_argument("--pitch", type=float, default=15)
    args = ap.parse_args()
    colors = [(200, 200, 210), (120, 170, 230), (230, 170, 120)]
    panels = []
    for k, path in enumerate(args.meshes):
        verts, faces = read_obj(path)
        panels.append(render(verts, faces, args.size, args.yaw, args.pitch, colors[k % len(colors)]))
    s = args.size
    rows = []
    for y in range(s):
        row = bytearray()
        for p in panels:
            row += p[3 * y * s:3 * (y + 1) * s]
        rows.append(row)
    write_png(args.output, s * len(panels), s, rows)


if __name__ == "__main__":
    main()
