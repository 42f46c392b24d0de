"""Shared helpers of the Python test suites: fixture paths, the shared data folder,
running the installed `surfalign` command, and reading back the files it writes."""

import json
import shutil
import struct
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parent.parent
DATA = REPO / "tests" / "data"
# The project's shared read-only data sits beside the repository (../shared/data).
SHARED = REPO / ".." / "shared" / "data"


def shared_path(*parts) -> Path:
    """A path under ../shared/data, or a pytest skip saying what is missing."""
    path = SHARED.joinpath(*parts)
    if not path.exists():
        pytest.skip(f"needs the shared data set ../shared/data/{'/'.join(parts)} "
                    "(not present beside this repository)")
    return path


def surfalign_command():
    """The installed console script next to this Python, else `python -m surfalign`."""
    script = Path(sys.executable).parent / "surfalign"
    return [str(script)] if script.exists() else [sys.executable, "-m", "surfalign"]


def run_surfalign(*args, cwd=None, timeout=600):
    return subprocess.run([*surfalign_command(), *map(str, args)], capture_output=True,
                          text=True, cwd=cwd, timeout=timeout)


def _find_engine():
    next_to_python = Path(sys.executable).parent / "surfalign-engine"
    if next_to_python.exists():
        return str(next_to_python)
    return shutil.which("surfalign-engine")


ENGINE = _find_engine()


@pytest.fixture(scope="module")
def engine():
    """The installed native executable `surfalign-engine`."""
    assert ENGINE, "surfalign-engine is not installed (make install puts it in .venv/bin)"
    return ENGINE


def run_engine(engine, *args, cwd=None):
    return subprocess.run([engine, *map(str, args)], capture_output=True, text=True,
                          cwd=cwd, timeout=300)


def assert_one_line(stderr, *fragments):
    """stderr holds exactly one line, and it says each of the fragments."""
    lines = stderr.strip().splitlines()
    assert len(lines) == 1, stderr
    for fragment in fragments:
        assert fragment in lines[0], stderr


def run_with_json(command, *args, out):
    """Runs command(*args, "--json", out); (the process, the JSON it wrote or None)."""
    proc = command(*args, "--json", out)
    return proc, strict_json(out.read_text()) if out.exists() else None


# Records or files the Python CLI refuses, with a fragment of the one line it prints.
BAD_INPUTS = [
    ("flat_2d.sdf", "record 1 (aspirin_2d_drawing): 2D coordinates (all z = 0): use --embed"),
    ("nan_coords.sdf", "record 1 (ethanol_nan): NaN or infinite coordinates"),
    ("overlapping_atoms.xyzr", "record 1 (overlapping_atoms): atoms 1 and 2 are on top"),
    ("unknown_element_iron.pdb", "(iron diaqua): no van der Waals radius for element Fe"),
    ("no_atoms.sdf", "record 1 (no_atoms): no atoms"),
    ("empty.sdf", ": empty file"),
    ("not_a_molecule.sdf", ": not an SDF/MOL file"),
    ("unknown_extension.xyz", ": unknown file type '.xyz'"),
]


def strict_json(text):
    """JSON as the standard defines it: NaN or Infinity anywhere is an error."""
    def refuse(name):
        raise ValueError(f"non-standard JSON constant {name}")
    return json.loads(text, parse_constant=refuse)


_PLY_TYPES = {"char": "b", "uchar": "B", "short": "h", "ushort": "H", "int": "i",
              "uint": "I", "float": "f", "double": "d", "int8": "b", "uint8": "B",
              "int16": "h", "uint16": "H", "int32": "i", "uint32": "I", "float32": "f",
              "float64": "d"}


def read_ply(path):
    """(header lines, vertex table {property: array}, faces (m, 3)) of a binary
    little-endian PLY with one vertex element and one face element of triangles."""
    raw = Path(path).read_bytes()
    end = raw.index(b"end_header\n") + len(b"end_header\n")
    header = raw[:end].decode("ascii").splitlines()
    assert header[0] == "ply" and header[1] == "format binary_little_endian 1.0", header[:2]
    elements, current = [], None
    for line in header[2:]:
        words = line.split()
        if words[0] == "element":
            current = {"name": words[1], "count": int(words[2]), "props": []}
            elements.append(current)
        elif words[0] == "property":
            current["props"].append(words[1:])
    vertex, face = elements
    assert vertex["name"] == "vertex" and face["name"] == "face"
    fmt = "<" + "".join(_PLY_TYPES[p[0]] for p in vertex["props"])
    size = struct.calcsize(fmt)
    body = raw[end:]
    rows = [struct.unpack_from(fmt, body, i * size) for i in range(vertex["count"])]
    table = np.array(rows, dtype=np.float64).reshape(vertex["count"], -1)
    vertices = {p[-1]: table[:, k] for k, p in enumerate(vertex["props"])}
    (_, count_type, index_type, _), = face["props"]
    face_fmt = "<" + _PLY_TYPES[count_type] + 3 * _PLY_TYPES[index_type]
    face_size = struct.calcsize(face_fmt)
    offset = vertex["count"] * size
    faces = []
    for i in range(face["count"]):
        n, *idx = struct.unpack_from(face_fmt, body, offset + i * face_size)
        assert n == 3
        faces.append(idx)
    assert offset + face["count"] * face_size == len(body), "trailing bytes after the faces"
    return header, vertices, np.array(faces, dtype=np.int64).reshape(-1, 3)


def mesh_area(xyz, faces):
    a, b, c = xyz[faces[:, 0]], xyz[faces[:, 1]], xyz[faces[:, 2]]
    return 0.5 * float(np.linalg.norm(np.cross(b - a, c - a), axis=1).sum())


def png_size(path):
    """(width, height) from a PNG's IHDR chunk; fails if the file is not a PNG."""
    raw = Path(path).read_bytes()
    assert raw[:8] == b"\x89PNG\r\n\x1a\n", "not a PNG file"
    assert raw[12:16] == b"IHDR"
    return struct.unpack(">II", raw[16:24])


def random_rigid_motion(rng, max_shift=10.0):
    """(R, t): a uniformly random proper rotation (QR of a Gaussian matrix, signs fixed,
    det +1) and a translation of up to max_shift Å per axis; x -> x @ R.T + t. The
    tests' one copy of scripts/bench_common.random_motion (tests import only the
    package, not the scripts)."""
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q = q * np.sign(np.diag(r))
    if np.linalg.det(q) < 0:
        q[:, 0] = -q[:, 0]
    return q, rng.uniform(-max_shift, max_shift, size=3)


def protein_sized_xyzr(path, n=1500):
    """Writes a compact lump of n carbon-sized atoms 1.6 Å apart on a grid: an input of
    protein size for the --max-atoms checks."""
    side = int(np.ceil(n ** (1 / 3)))
    grid = np.stack(np.meshgrid(*[np.arange(side)] * 3, indexing="ij"), -1).reshape(-1, 3)
    with open(path, "w") as f:
        for x, y, z in grid[:n] * 1.6:
            f.write(f"{x:.3f} {y:.3f} {z:.3f} 1.70\n")
