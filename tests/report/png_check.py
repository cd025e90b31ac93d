#!/usr/bin/env python3
"""Reads a PNG with the standard library only (zlib) and checks that it is not blank.

  png_check.py FILE [--size W H] [--min-colors N] [--min-ink F] [--color RRGGBB:N]...
  png_check.py FILE --crop X Y W H OUT

Prints the size, the number of distinct colours and the share of pixels that differ from the
most common colour (the page background); exits 1 when the image is not W x H, has fewer than
--min-colors colours, less than --min-ink of such pixels, or fewer than N pixels of exactly the
colour RRGGBB (e.g. a plot's line colour). --crop writes a part of the image as a new PNG (to
look at a tall screenshot piece by piece).
"""
import struct
import sys
import zlib
from collections import Counter


def read_png(path):
    with open(path, 'rb') as f:
        data = f.read()
    if data[:8] != b'\x89PNG\r\n\x1a\n':
        raise ValueError(f'{path}: not a PNG')
    pos, idat, header = 8, [], None
    while pos < len(data):
        length, kind = struct.unpack('>I4s', data[pos:pos + 8])
        body = data[pos + 8:pos + 8 + length]
        pos += 12 + length
        if kind == b'IHDR':
            header = struct.unpack('>IIBBBBB', body)
        elif kind == b'IDAT':
            idat.append(body)
        elif kind == b'IEND':
            break
    width, height, depth, color, _, _, interlace = header
    channels = {0: 1, 2: 3, 4: 2, 6: 4}.get(color)
    if depth != 8 or channels is None or interlace:
        raise ValueError(f'{path}: only 8-bit, non-interlaced grey/RGB/RGBA PNGs are read')
    raw = zlib.decompress(b''.join(idat))
    stride = width * channels
    rows, prev = [], bytearray(stride)
    for y in range(height):
        kind = raw[y * (stride + 1)]
        line = bytearray(raw[y * (stride + 1) + 1:(y + 1) * (stride + 1)])
        for i in range(stride):
            a = line[i - channels] if i >= channels else 0
            b = prev[i]
            c = prev[i - channels] if i >= channels else 0
            if kind == 1:
                line[i] = (line[i] + a) & 255
            elif kind == 2:
                line[i] = (line[i] + b) & 255
            elif kind == 3:
                line[i] = (line[i] + (a + b) // 2) & 255
            elif kind == 4:
                p = a + b - c
                pa, pb, pc = abs(p - a), abs(p - b), abs(p - c)
                line[i] = (line[i] + (a if pa <= pb and pa <= pc else b if pb <= pc else c)) & 255
        rows.append(bytes(line))
        prev = line
    return width, height, channels, rows


def write_png(path, width, height, channels, rows):
    color = {1: 0, 2: 4, 3: 2, 4: 6}[channels]
    raw = b''.join(b'\x00' + r for r in rows)

    def chunk(kind, body):
        return struct.pack('>I', len(body)) + kind + body + struct.pack('>I', zlib.crc32(kind + body))

    with open(path, 'wb') as f:
        f.write(b'\x89PNG\r\n\x1a\n' + chunk(b'IHDR', struct.pack('>IIBBBBB', width, height, 8, color, 0, 0, 0))
                + chunk(b'IDAT', zlib.compress(raw, 6)) + chunk(b'IEND', b''))


def main(argv):
    path, min_colors, min_ink, crop, size, colors = argv[1], 16, 0.02, None, None, []
    i = 2
    while i < len(argv):
        if argv[i] == '--min-colors':
            min_colors, i = int(argv[i + 1]), i + 2
        elif argv[i] == '--min-ink':
            min_ink, i = float(argv[i + 1]), i + 2
        elif argv[i] == '--size':
            size, i = (int(argv[i + 1]), int(argv[i + 2])), i + 3
        elif argv[i] == '--color':
            rgb, count = argv[i + 1].split(':')
            colors.append((bytes.fromhex(rgb), int(count)))
            i += 2
        elif argv[i] == '--crop':
            crop, i = (int(argv[i + 1]), int(argv[i + 2]), int(argv[i + 3]), int(argv[i + 4]), argv[i + 5]), i + 6
        else:
            raise SystemExit(f'png_check.py: unknown argument {argv[i]}')
    width, height, channels, rows = read_png(path)
    if crop:
        x, y, w, h, out = crop
        part = [r[x * channels:(x + w) * channels] for r in rows[y:y + h]]
        write_png(out, w, len(part), channels, part)
        return 0
    # Every 4th pixel of every 4th row: plenty for a blank / not-blank decision, and quick.
    counts = Counter()
    for r in rows[::4]:
        for x in range(0, width * channels, 4 * channels):
            counts[r[x:x + channels]] += 1
    total = sum(counts.values())
    background = counts.most_common(1)[0][1]
    ink = 1 - background / total
    print(f'{path}: {width}x{height}, {len(counts)} colours, {100 * ink:.1f} % of pixels not background')
    ok = True
    if size and (width, height) != size:
        print(f'{path}: expected {size[0]}x{size[1]}')
        ok = False
    if len(counts) < min_colors or ink < min_ink:
        print(f'{path}: looks blank (needs >= {min_colors} colours and >= {100 * min_ink:.1f} % not background)')
        ok = False
    for rgb, need in colors:
        # Exact matches of the colour's bytes at pixel boundaries, over every row.
        pattern = rgb if channels == 3 else rgb + b'\xff' if channels == 4 else None
        if pattern is None:
            raise SystemExit(f'{path}: --color needs an RGB or RGBA image')
        found = 0
        for r in rows:
            p = r.find(pattern)
            while p >= 0:
                if p % channels == 0:
                    found += 1
                p = r.find(pattern, p + 1)
        print(f'{path}: {found} pixels of #{rgb.hex()}')
        if found < need:
            print(f'{path}: needs >= {need} pixels of #{rgb.hex()}')
            ok = False
    return 0 if ok else 1


if __name__ == '__main__':
    sys.exit(main(sys.argv))
