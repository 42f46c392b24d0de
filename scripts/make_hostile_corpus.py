"""Writes the hostile-input corpus, tests/data/hostile/: small PQR and XYZR files that
once crashed, hung, ran out of memory or gave a wrong answer with exit 0 (issue 14),
and manifest.json, which says for each what both command lines must do with it:

  "expect": "error"  one line on stderr containing "message" (a string, or one per
                     command where they word it differently) and naming the file,
                     unless an option is at fault; a non-zero exit (per command in
                     "exit" when they differ), no output file left behind;
  "expect": "ok"     exit 0 and the record's figures in "check" ({field: [value,
                     relative tolerance]}), each worked out here independently.

Run from the repository root: python scripts/make_hostile_corpus.py
"""
import json
import math
from pathlib import Path

OUT = Path(__file__).resolve().parent.parent / "tests" / "data" / "hostile"

# A small molecule (a bent chain of five carbons) for the cases that break one thing.
BASE = [(0.0, 0.0, 0.0), (1.5, 0.0, 0.0), (2.2, 1.3, 0.0), (3.7, 1.3, 0.3), (4.4, 2.6, 0.3)]
CARBON = 1.7


def xyzr(rows, end="\n"):
    return end.join(f"{x:.3f} {y:.3f} {z:.3f} {r}" if not isinstance(x, str) else
                    f"{x} {y:.3f} {z:.3f} {r}" for x, y, z, r in rows) + end


def pqr(rows, end="\n"):
    lines = [f"HETATM{i + 1:5d}  C{i + 1:<2d} LIG A   1    {x:8.3f}{y:8.3f}{z:8.3f}  0.0000 {r:.4f}"
             for i, (x, y, z, r) in enumerate(rows)]
    return end.join(lines) + end


def base_rows(radius=CARBON):
    return [(x, y, z, radius) for x, y, z in BASE]


def sphere_area(r):
    return 4 * math.pi * r * r


CASES = []


def at_line(n):
    """How each command line names line n of the file in its message."""
    return {"surfalign-engine": f":{n}:", "surfalign": f"line {n}"}


def case(name, text, expect, why, message=None, args=(), check=None, exit=None):
    CASES.append({"name": name, "file": name, "expect": expect, "why": why,
                  "message": message, "args": list(args), "check": check or {},
                  "exit": exit or {}})
    (OUT / name).write_bytes(text.encode())


def build():
    OUT.mkdir(parents=True, exist_ok=True)
    for old in OUT.iterdir():
        old.unlink()
    rows = base_rows()
    case("small_molecule.xyzr", xyzr(rows), "ok",
         "the reference for the cases below: five carbons read and meshed",
         check={"n_atoms": [5, 0]})
    far = list(rows)
    far[1] = ("1e308", 0.0, 0.0, CARBON)
    case("coordinate_1e308.xyzr", xyzr(far), "error",
         "was area 0, volume 0 and a 'closed' mesh with exit 0",
         message="coordinates must lie within")
    case("radii_all_0.01.xyzr", xyzr(base_rows(0.01)), "error",
         "was 0 vertices with exit 0", message="smaller than the mesh edge")
    case("probe_0.05.xyzr", xyzr(rows), "error",
         "a probe below the mesh edge gave half the vertices and +21 % volume",
         message="probe radius 0.05", args=["--probe", "0.05"],
         exit={"surfalign-engine": 2, "surfalign": 2})
    case("two_atoms_1e5_apart.xyzr", xyzr([(0, 0, 0, CARBON), (1e5, 0, 0, CARBON)]), "ok",
         "was 'internal error: MemoryError' in Python: two separate spheres",
         check={"area": [2 * sphere_area(CARBON), 0.005]})
    case("identical_atoms_5000.xyzr", xyzr([(1.0, 2.0, 3.0, CARBON)] * 5000), "error",
         "took 1.4 GB and 7.8 s", message="on top of each other")
    case("sphere_radius_100.xyzr", xyzr([(0, 0, 0, 100.0)]), "error",
         "took 108 s and 3.2 GB in points", message="radius 100")
    nan = list(rows)
    nan[2] = (*BASE[2], "nan")
    case("radius_nan.xyzr", xyzr(nan), "error", "was called 'radius <= 0'",
         message="not a number")
    inf = list(rows)
    inf[2] = (*BASE[2], "inf")
    case("radius_inf.xyzr", xyzr(inf), "error", "was called 'radius <= 0'",
         message="not a number")
    moved = [(0.3 * ((i + j) % 2), 1.5 * i, 1.5 * j, CARBON) for i in range(8) for j in range(8)]
    moved.append((9e4, 0.0, 0.0, CARBON))
    case("atom_moved_9e4.xyzr", xyzr(moved), "error",
         "one atom moved far away peaked at 9.6 GB before 'too large'",
         message="surface grid")
    case("cr_line_ends.xyzr", xyzr(rows, end="\r"), "ok",
         "lone CR line ends: 1 of the atoms was read", check={"n_atoms": [5, 0]})
    case("cr_line_ends.pqr", pqr(rows, end="\r"), "ok",
         "lone CR line ends: 1 of the atoms was read", check={"n_atoms": [5, 0]})
    extra = xyzr(rows).splitlines()
    extra[1] += " 7"
    case("xyzr_extra_field.xyzr", "\n".join(extra) + "\n", "error",
         "a fifth field was ignored", message=at_line(2))
    wide = xyzr(rows).splitlines()
    wide[1] += " 1" * 200000
    case("xyzr_200000_fields.xyzr", "\n".join(wide) + "\n", "error",
         "200,000 fields on a line were ignored", message=at_line(2))
    hexed = xyzr(rows).splitlines()
    hexed[0] = "0x0p0 0.000 0.000 1.7"
    case("xyzr_hex_float.xyzr", "\n".join(hexed) + "\n", "error",
         "a hexadecimal float was taken as a number", message=at_line(1))
    atomxx = pqr(rows).splitlines()
    atomxx[2] = "ATOMXX" + atomxx[2][6:]
    case("pqr_atomxx_record.pqr", "\n".join(atomxx) + "\n", "error",
         "an ATOMXX record was read as ATOM", message="ATOMXX")
    chain = "".join(f"ATOM {i + 1} C{i + 1} LIG A 1 {x:.3f} {y:.3f} {z:.3f} 0.0000\n"
                    for i, (x, y, z) in enumerate(BASE))
    case("pqr_chain_id_no_radius.pqr", chain, "error",
         "with a chain ID and no radius the fields shifted: residue number as x, "
         "charge as radius", message=at_line(1))
    # Whitespace-separated, each number 7 characters and one space: the PDB columns
    # 31-54 hold y, z and the charge, one number each, right-justified.
    spaced = "".join(f"ATOM {10001 + i} C{i + 1} LIG A 10 {x - 50:.3f} {y - 40:.3f} "
                     f"{z - 30:.3f} -0.1000 {CARBON:.4f}\n" for i, (x, y, z) in enumerate(BASE))
    case("pqr_whitespace_columns_hold_y_z_charge.pqr", spaced, "ok",
         "surfalign-engine refused it: the columns 31-54 it took for x y z disagreed with "
         "the fields", check={"n_atoms": [5, 0]})
    (OUT / "manifest.json").write_text(json.dumps(
        {"about": "expected outcomes; written by scripts/make_hostile_corpus.py",
         "cases": CASES}, indent=1) + "\n")
    print(f"{len(CASES)} cases in {OUT}")


if __name__ == "__main__":
    build()
