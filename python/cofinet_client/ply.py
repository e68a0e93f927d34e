"""Reads the points of a PLY file (ascii or binary, any vertex properties) as an (N, 3) float32 array, so that
a script can register PLY scans without Open3D."""

import numpy as np

_TYPES = {
    "char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1",
    "short": "i2", "int16": "i2", "ushort": "u2", "uint16": "u2",
    "int": "i4", "int32": "i4", "uint": "u4", "uint32": "u4",
    "float": "f4", "float32": "f4", "double": "f8", "float64": "f8",
}  # fmt: skip


def read_ply(path) -> np.ndarray:
    """The ``x y z`` of every vertex of the PLY file at ``path``, (N, 3) float32.

    Supports the ascii, binary_little_endian and binary_big_endian formats; vertex properties other than
    x, y, z are skipped. Elements before the vertices must not hold lists (faces come after them in the
    files scanners write). Raises ValueError on anything else.
    """
    with open(path, "rb") as f:
        if f.readline().strip() != b"ply":
            raise ValueError(f"{path}: not a PLY file")
        fmt, elements = None, []
        while True:
            line = f.readline()
            if not line:
                raise ValueError(f"{path}: header without end_header")
            words = line.decode("ascii", "replace").split()
            if not words or words[0] in ("comment", "obj_info"):
                continue
            if words[0] == "end_header":
                break
            if words[0] == "format":
                fmt = words[1]
            elif words[0] == "element":
                elements.append((words[1], int(words[2]), []))
            elif words[0] == "property":
                if not elements:
                    raise ValueError(f"{path}: property before any element")
                if words[1] == "list":
                    elements[-1][2].append((words[4], None))
                else:
                    if words[1] not in _TYPES:
                        raise ValueError(f"{path}: unknown property type {words[1]!r}")
                    elements[-1][2].append((words[2], _TYPES[words[1]]))
        if fmt not in ("ascii", "binary_little_endian", "binary_big_endian"):
            raise ValueError(f"{path}: unknown format {fmt!r}")
        for name, count, props in elements:
            if name == "vertex":
                break
            if any(t is None for _, t in props):
                raise ValueError(f"{path}: element {name!r} with a list before the vertices")
            _skip(f, fmt, count, props)
        else:
            raise ValueError(f"{path}: no vertex element")
        names = [p for p, _ in props]
        for axis in "xyz":
            if axis not in names:
                raise ValueError(f"{path}: the vertices have no {axis!r} property")
        if any(t is None for _, t in props):
            raise ValueError(f"{path}: vertex properties that are lists")
        if fmt == "ascii":
            rows = np.loadtxt(f, max_rows=count, ndmin=2, usecols=[names.index(a) for a in "xyz"])
            if len(rows) != count:
                raise ValueError(f"{path}: {len(rows)} of {count} vertices")
            return rows.astype(np.float32)
        order = "<" if fmt == "binary_little_endian" else ">"
        dtype = np.dtype([(p, order + t) for p, t in props])
        data = np.fromfile(f, dtype=dtype, count=count)
        if len(data) != count:
            raise ValueError(f"{path}: {len(data)} of {count} vertices")
        return np.stack([data[a] for a in "xyz"], axis=1).astype(np.float32)


def _skip(f, fmt, count, props) -> None:
    if fmt == "ascii":
        for _ in range(count):
            f.readline()
    else:
        f.seek(count * sum(np.dtype(t).itemsize for _, t in props), 1)
