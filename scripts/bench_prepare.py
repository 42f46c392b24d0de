"""Preparation speed: what it costs to turn a ligand file into the surface surfalign
aligns, and what a screen of 100 probes costs against rdShapeAlign, in the same run.

1. Per CCDC crystal ligand (../shared/data/ccdc_protein_ligand_complexes_2025_ligands,
   all 486 MOL2 files), on one core (the process is pinned, the engine gets threads=1):
   the median seconds of each stage, perception (RDKit: reading, hydrogens, features,
   charges, Crippen contributions), mesh, points and properties, and of their total
   against the goal of 50 ms.
2. `surfalign align` of one reference against 100 CCDC ligands, wall time with
   --threads 1 and --threads 2 (speed-up goal 1.8x), next to rdShapeAlign's prepare
   (PrepareConformer of the reference and each probe, from the same files read by
   RDKit) + AlignShapes of the same 100 pairs on one core. CPU seconds are reported
   next to wall seconds: on a shared machine they say what the work cost, and the
   wall time what the threads made of it.

    python scripts/bench_prepare.py [--limit N] [--repeats R] [--json out.json]

Prints a table and writes a JSON record (bench_prepare.json by default).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import surfalign
from surfalign.files import write_json

from bench_common import CCDC, machine, median, pin_to_one_cpu, versions

GOAL_MS = 50.0
SPEEDUP_GOAL = 1.8
STAGES = ("perception", "surface", "points", "properties")


def prepare_stages(paths) -> list:
    """Seconds per stage of each ligand (one core); None for a ligand that failed."""
    rows = []
    for path in paths:
        t0, c0 = time.perf_counter(), time.process_time()
        try:
            record = next(iter(surfalign.read_molecules(path)))
            if isinstance(record, surfalign.RecordError):
                raise ValueError(str(record))
            read = time.perf_counter() - t0
            p = surfalign.prepare(record, threads=1, keep_surface=False)
        except (ValueError, RuntimeError) as e:
            rows.append({"name": path.stem, "error": str(e)})
            continue
        s = dict(p.seconds)
        s["perception"] += read             # reading and hydrogens are RDKit's part too
        s["total"] = sum(s[k] for k in STAGES)
        # CPU seconds of the whole preparation: what a core spent, whatever else ran
        s["cpu_total"] = time.process_time() - c0
        rows.append({"name": path.stem, "n_atoms": p.molecule.n_atoms,
                     "n_points": p.n_points, **s})
    return rows


def surfalign_align_wall(reference, probes, threads: int, repeats: int) -> tuple:
    """Median wall seconds and CPU seconds (user + system) of the `surfalign align`
    command line."""
    import resource
    script = Path(sys.executable).parent / "surfalign"
    command = [str(script)] if script.exists() else [sys.executable, "-m", "surfalign"]
    times, cpu = [], []
    with tempfile.TemporaryDirectory() as tmp:
        for r in range(repeats):
            out = Path(tmp) / f"align_{threads}_{r}.json"
            before = resource.getrusage(resource.RUSAGE_CHILDREN)
            t0 = time.perf_counter()
            proc = subprocess.run([*command, "align", str(reference), *map(str, probes),
                                   "--threads", str(threads), "--json", str(out), "--quiet"],
                                  capture_output=True, text=True)
            times.append(time.perf_counter() - t0)
            after = resource.getrusage(resource.RUSAGE_CHILDREN)
            cpu.append(after.ru_utime - before.ru_utime + after.ru_stime - before.ru_stime)
            if proc.returncode not in (0, 1):
                raise RuntimeError(f"surfalign align failed: {proc.stderr.strip()}")
    return median(times), median(cpu)


def rdshape_wall(reference, probes, repeats: int) -> float:
    """Median seconds of rdShapeAlign: read (RDKit, hydrogens kept as in the file),
    PrepareConformer and AlignShapes of each pair."""
    from rdkit import Chem
    from rdkit.Chem import rdShapeAlign

    def read(path):
        return Chem.MolFromMol2File(str(path), removeHs=False)

    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        opts = rdShapeAlign.ShapeInputOptions()
        ref = rdShapeAlign.PrepareConformer(read(reference), -1, opts)
        for path in probes:
            mol = read(path)
            if mol is None:
                continue
            rdShapeAlign.AlignShapes(ref, rdShapeAlign.PrepareConformer(mol, -1, opts), 1.0)
        times.append(time.perf_counter() - t0)
    return median(times)


def ms(v):
    return "-" if v is None else f"{1000 * v:8.1f}"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--limit", type=int, default=None, help="first N ligands only")
    parser.add_argument("--repeats", type=int, default=3,
                        help="runs of each timed align command (median)")
    parser.add_argument("--json", default="bench_prepare.json")
    args = parser.parse_args(argv)
    if not CCDC.exists():
        print(f"needs {CCDC} (the shared data set)", file=sys.stderr)
        return 2
    paths = sorted(CCDC.glob("*.mol2"))
    reference, probes = paths[0], paths[1:101]

    # 2 first, on every core the process may use: wall times of the command lines.
    wall, cpu_seconds = {}, {}
    for n in (1, 2):
        wall[f"surfalign_threads_{n}"], cpu_seconds[f"surfalign_threads_{n}"] = \
            surfalign_align_wall(reference, probes, n, args.repeats)
    cpu = pin_to_one_cpu()
    wall["rdshapealign"] = rdshape_wall(reference, probes, args.repeats)
    speedup = wall["surfalign_threads_1"] / wall["surfalign_threads_2"]

    # 1, pinned to one core.
    rows = prepare_stages(paths[:args.limit] if args.limit else paths)
    ok = [r for r in rows if "error" not in r]
    medians = {k: median([r[k] for r in ok]) for k in (*STAGES, "total", "cpu_total")}

    print(f"preparation per CCDC ligand, one core (cpu {cpu}), {len(ok)} of {len(rows)}:")
    print(f"{'stage':<12} {'median ms':>9}")
    for k in (*STAGES, "total", "cpu_total"):
        print(f"{k:<12} {ms(medians[k]):>9}")
    print(f"goal         {GOAL_MS:8.1f}  ({'met' if medians['total'] * 1000 <= GOAL_MS else 'not met'})")
    print()
    print(f"1 reference x {len(probes)} probes, wall seconds (median of {args.repeats}):")
    print(f"  surfalign align --threads 1   {wall['surfalign_threads_1']:8.2f}"
          f"   (CPU {cpu_seconds['surfalign_threads_1']:.2f})")
    print(f"  surfalign align --threads 2   {wall['surfalign_threads_2']:8.2f}"
          f"   (CPU {cpu_seconds['surfalign_threads_2']:.2f})"
          f"   speed-up {speedup:.2f}x (goal {SPEEDUP_GOAL}x)")
    print(f"  rdShapeAlign prepare + align  {wall['rdshapealign']:8.2f}   (one core)")
    failed = [r for r in rows if "error" in r]
    for r in failed:
        print(f"  failed: {r['name']}: {r['error']}")
    write_json(args.json, {
        "benchmark": "prepare", "machine": machine(), "versions": versions(),
        "cpu": cpu, "goal_ms": GOAL_MS, "speedup_goal": SPEEDUP_GOAL,
        "median_seconds": medians, "n_ligands": len(rows), "n_failed": len(failed),
        "align_100": {**wall, "speedup": speedup,
                      "cpu_seconds": cpu_seconds, "reference": reference.name,
                      "n_probes": len(probes), "nproc": os.cpu_count()},
        "rows": rows,
    })
    print(f"\nwritten: {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
