"""The ctypes mirrors have the layout of the Rust types (pinned beside them in protocol/src/lib.rs)."""

import ctypes as C
import os
import struct
import tempfile
import unittest

import numpy as np

from cofinet_client import _wire as w
from cofinet_client import read_ply


def offsets(t, names):
    return [getattr(t, n).offset for n in names]


class Layout(unittest.TestCase):
    def test_request_header(self):
        self.assertEqual((C.sizeof(w.RequestHeader), C.alignment(w.RequestHeader)), (192, 16))
        names = ["request_id", "reply_to_lo", "n_src", "preset", "deadline_ms", "guess"]
        self.assertEqual(offsets(w.RequestHeader, names), [8, 16, 32, 40, 52, 56])

    def test_response_header(self):
        self.assertEqual((C.sizeof(w.ResponseHeader), C.alignment(w.ResponseHeader)), (760, 8))
        names = ["transform", "inliers", "flags", "timings", "queue_us", "message", "information", "dropped"]
        self.assertEqual(offsets(w.ResponseHeader, names), [16, 144, 164, 168, 256, 272, 464, 752])

    def test_status_and_correspondence(self):
        self.assertEqual((C.sizeof(w.Correspondence), C.alignment(w.Correspondence)), (12, 4))
        self.assertEqual((C.sizeof(w.StatusRequest), C.alignment(w.StatusRequest)), (32, 16))
        self.assertEqual(w.StatusRequest.reply_to_lo.offset, 16)
        self.assertEqual((C.sizeof(w.StatusReport), C.alignment(w.StatusReport)), (616, 8))
        names = ["uptime_s", "engine", "device", "weights", "stages", "queue", "service"]
        self.assertEqual(offsets(w.StatusReport, names), [24, 56, 88, 152, 408, 584, 600])

    def test_u128_halves_are_little_endian(self):
        h = w.RequestHeader()
        h.reply_to_lo, h.reply_to_hi = w.split_u128((7 << 64) | 5)
        raw = bytes(h)[16:32]
        self.assertEqual(int.from_bytes(raw, "little"), (7 << 64) | 5)

    def test_fixed_text(self):
        self.assertEqual(w._text(b"busy\0\0\0"), "busy")
        self.assertEqual(w._text(b"\xff\xfe\0"), "")


class Ply(unittest.TestCase):
    def write(self, body: bytes) -> str:
        with tempfile.NamedTemporaryFile(suffix=".ply", delete=False) as f:
            f.write(body)
        self.addCleanup(os.unlink, f.name)
        return f.name

    def test_binary_with_extra_properties(self):
        header = (
            b"ply\nformat binary_little_endian 1.0\ncomment c\nelement vertex 2\nproperty double z\n"
            b"property float x\nproperty uchar red\nproperty float y\nelement face 1\n"
            b"property list uchar int vertex_indices\nend_header\n"
        )
        rows = struct.pack("<dfBf", 3.0, 1.0, 9, 2.0) + struct.pack("<dfBf", 6.0, 4.0, 9, 5.0)
        p = read_ply(self.write(header + rows + b"\x03\0\0\0\0"))
        np.testing.assert_array_equal(p, [[1, 2, 3], [4, 5, 6]])
        self.assertEqual(p.dtype, np.float32)

    def test_ascii(self):
        body = (
            b"ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float y\n"
            b"property float z\nend_header\n1 2 3\n4 5 6\n"
        )
        np.testing.assert_array_equal(read_ply(self.write(body)), [[1, 2, 3], [4, 5, 6]])

    def test_refuses_what_it_cannot_read(self):
        for body, why in [
            (b"PLY\n", "not a PLY"),
            (b"ply\nformat binary_little_endian 1.0\nelement vertex 1\nproperty float x\nend_header\n", "'y'"),
            (
                b"ply\nformat binary_little_endian 1.0\nelement vertex 2\nproperty float x\nproperty float y\n"
                b"property float z\nend_header\n" + b"\0" * 12,
                "1 of 2",
            ),
        ]:
            with self.assertRaisesRegex(ValueError, why):
                read_ply(self.write(body))


if __name__ == "__main__":
    unittest.main()
