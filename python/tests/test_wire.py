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
    """Every field's offset, as the Rust compiler lays out the `#[repr(C)]` types (the landmarks are pinned
    beside them too, protocol/src/lib.rs)."""

    def assert_layout(self, t, size, align, fields):
        self.assertEqual((C.sizeof(t), C.alignment(t)), (size, align))
        self.assertEqual({n: getattr(t, n).offset for n, *_ in t._fields_ if n != "_align"}, fields)

    def test_request_header(self):
        fields = {"version": 0, "flags": 4, "request_id": 8, "reply_to_lo": 16, "reply_to_hi": 24, "n_src": 32}
        fields |= {"n_tgt": 36, "preset": 40, "voxel_size": 44, "samples": 48, "deadline_ms": 52, "matches": 56}
        fields |= {"estimator": 60, "guess": 64}
        self.assert_layout(w.RequestHeader, 192, 16, fields)

    def test_response_header(self):
        fields = {"version": 0, "status": 4, "request_id": 8, "transform": 16, "inliers": 144}
        fields |= {"n_correspondences": 148, "overlap": 152, "inlier_rmse": 156, "confidence": 160, "flags": 164}
        fields |= {"timings": 168, "queue_us": 256, "service_us": 264, "message": 272, "information": 464}
        fields |= {"dropped": 752, "pose_source": 760, "clique": 764}
        self.assert_layout(w.ResponseHeader, 768, 8, fields)
        timings = {name: 8 * i for i, name in enumerate(w.STAGE_NAMES)}
        self.assert_layout(w.StageTimings, 88, 8, timings)

    def test_status_and_correspondence(self):
        self.assert_layout(w.Correspondence, 12, 4, {"src": 0, "tgt": 4, "confidence": 8})
        fields = {"version": 0, "reserved": 4, "_pad": 8, "reply_to_lo": 16, "reply_to_hi": 24}
        self.assert_layout(w.StatusRequest, 32, 16, fields)
        fields = {"version": 0, "ready": 4, "pid": 8, "queue_depth": 12, "queue_capacity": 16, "max_points": 20}
        fields |= {"uptime_s": 24, "requests_ok": 32, "requests_failed": 40, "requests_busy": 48, "engine": 56}
        fields |= {"device": 88, "weights": 152, "stages": 408, "queue": 584, "service": 600}
        self.assert_layout(w.StatusReport, 616, 8, fields)
        self.assert_layout(w.StageStats, 16, 8, {"p50_us": 0, "p99_us": 8})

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
