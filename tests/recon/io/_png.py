"""PNG files written byte by byte, for inputs no image library would make."""

import struct
import zlib


def huge_png(path, width, height, bits=1):
    """A valid all-black greyscale PNG of ``width`` x ``height``: a few hundred kB on disk."""

    def chunk(kind, data):
        return (
            struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))
        )

    assert height % 500 == 0
    rows = bytes((width * bits + 7) // 8 + 1) * 500  # filter byte + packed bits, 500 rows at once
    z = zlib.compressobj(1)
    data = b"".join(z.compress(rows) for _ in range(height // 500)) + z.flush()
    header = struct.pack(">IIBBBBB", width, height, bits, 0, 0, 0, 0)
    path.write_bytes(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", header) + chunk(b"IDAT", data)
                     + chunk(b"IEND", b""))  # fmt: skip
    return path
