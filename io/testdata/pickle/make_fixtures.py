"""Writes the pickle fixtures of io/src/pickle.rs's tests, without NumPy or PyTorch installed.

Stand-ins for numpy.ndarray and numpy.dtype reduce exactly as NumPy's do (`_reconstruct` + state for
protocols 2-4, `_frombuffer` with an in-band PickleBuffer for protocol 5; dtype args ('f8', False, True),
state (3, '<', None, None, None, -1, -1, 0)), so Python's own pickler writes the bytes NumPy would.
Run: python3 make_fixtures.py (writes next to itself).
"""
import io, os, pickle, struct, sys, types, zipfile

np = types.ModuleType("numpy"); core = types.ModuleType("numpy.core")
multiarray = types.ModuleType("numpy.core.multiarray"); numeric = types.ModuleType("numpy.core.numeric")

def _reconstruct(*args): raise NotImplementedError
def _frombuffer(*args): raise NotImplementedError
_reconstruct.__module__, _reconstruct.__qualname__ = "numpy.core.multiarray", "_reconstruct"
_frombuffer.__module__, _frombuffer.__qualname__ = "numpy.core.numeric", "_frombuffer"

class dtype:
    def __init__(self, code): self.code = code
    def __reduce__(self): return (dtype, (self.code, False, True), (3, "<", None, None, None, -1, -1, 0))

class ndarray:
    def __init__(self, shape, code, values, kind):
        self.shape, self.dtype, self.values, self.kind = tuple(shape), code, list(values), kind
    def raw(self): return struct.pack("<%d%s" % (len(self.values), self.kind), *self.values)
    def __reduce_ex__(self, proto):
        if proto >= 5:
            return (_frombuffer, (pickle.PickleBuffer(bytearray(self.raw())), self.dtype, self.shape, "C"))
        return (_reconstruct, (ndarray, (0,), b"b"), (1, self.shape, self.dtype, False, self.raw()))

for cls, mod in ((dtype, "numpy"), (ndarray, "numpy")):
    cls.__module__ = mod
np.dtype, np.ndarray, np.core = dtype, ndarray, core
multiarray._reconstruct, numeric._frombuffer = _reconstruct, _frombuffer
sys.modules.update({"numpy": np, "numpy.core": core, "numpy.core.multiarray": multiarray, "numpy.core.numeric": numeric})

here = os.path.dirname(os.path.abspath(__file__))
f8, f4 = dtype("f8"), dtype("f4")  # one instance each: later arrays reference it through the memo

# A pair list in the reference's layout: two pairs, rotations about z by 90 and -30 degrees.
c, s = 0.8660254037844387, 0.5
info = {
    "src": ["train/scene-a/cloud_bin_1.pth", "train/scene-a/cloud_bin_2.pth"],
    "tgt": ["train/scene-a/cloud_bin_0.pth", "train/scene-a/cloud_bin_0.pth"],
    "rot": ndarray((2, 3, 3), f8, [0, -1, 0, 1, 0, 0, 0, 0, 1, c, s, 0, -s, c, 0, 0, 0, 1], "d"),
    "trans": ndarray((2, 3, 1), f8, [0.5, -0.25, 1.0, -1.5, 2.0, 0.125], "d"),
    "overlap": ndarray((2,), f8, [0.75, 0.3125], "d"),
}
for proto in (2, 4, 5):
    with open(os.path.join(here, f"info_p{proto}.pkl"), "wb") as f:
        pickle.dump(info, f, protocol=proto)

# A fragment as torch.save writes a NumPy array: a zip whose <name>/data.pkl is a protocol-2 pickle.
points = ndarray((4, 3), f4, [0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 1.5], "f")
buf = io.BytesIO()
with zipfile.ZipFile(buf, "w", zipfile.ZIP_STORED) as z:
    z.writestr("cloud_bin_0/data.pkl", pickle.dumps(points, protocol=2))
    z.writestr("cloud_bin_0/version", "3\n")
with open(os.path.join(here, "cloud_bin_0.pth"), "wb") as f:
    f.write(buf.getvalue())
