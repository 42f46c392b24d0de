"""Preparation speed: what it costs to turn a ligand file into the surface surfalign
aligns, and what a screen of 100 probes costs against rdShapeAlign, in the same run.

1. Per CCDC crystal ligand (../shared/data/ccdc_protein_ligand_complexes_2025_ligands,
   all 486 MOL2 files), on one core (the process is pinned, the engine gets threads=1):
   the median seconds of each stage, perception (RDKit: reading, hydrogens, features,
   charges, Crippen contributions), mesh, points and properties, wall and CPU (the
   thread's own clock: what the work cost, whatever else the machine ran), and of their
   total against the goal of 50 ms.
2. `surfalign align` of one reference against 100 CCDC ligands (--probes), wall time with
   --threads 1 and --threads 2 (speed-up goal 1.8x), next to rdShapeAlign's prepare
   (PrepareConformer of the reference and each probe, from the same files read by
   RDKit) + AlignShapes of the same 100 pairs on one core. CPU seconds are reported
   next to wall seconds: on a shared machine they say what the work cost, and the
   wall time what the threads made of it.
3. A parallel profile of the same `surfalign align` runs that does not depend on the
   machine's load: the command is run in-process with its worker pool timed (CPU
   seconds of each worker thread, of the work outside the pool, and of RDKit's
   perception, which holds the GIL, and of the imports), from which the speed-up two
   free cores would give follows: the two-thread run's CPU over (imports + work outside
   the pool + the busiest worker's CPU, or the GIL-held CPU if that is more).

    python scripts/bench_prepare.py [--limit N] [--repeats R] [--json out.json]
    python scripts/bench_prepare.py --quick     # 100 ligands, 30 probes, 1 repeat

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

# Run in a child process: `surfalign align` in-process with its worker pool and RDKit's
# perception timed by the threads' own CPU clocks. Prints one JSON line.
PROFILE_CHILD = r"""
import time
start = time.process_time()
import json, sys, threading
import concurrent.futures as cf
lock = threading.Lock()
workers, perception = {}, [0.0]
Pool = cf.ThreadPoolExecutor
class TimedPool(Pool):
    def submit(self, fn, *args, **kwargs):
        def timed():
            c0 = time.thread_time()
            try:
                return fn(*args, **kwargs)
            finally:
                with lock:
                    k = threading.get_ident()
                    workers[k] = workers.get(k, 0.0) + time.thread_time() - c0
        return super().submit(timed)
cf.ThreadPoolExecutor = TimedPool
import importlib
sa = importlib.import_module("surfalign.align")    # the module, not the function
perceive = sa._perceive
def timed_perceive(*args, **kwargs):
    c0 = time.thread_time()
    try:
        return perceive(*args, **kwargs)
    finally:
        with lock:
            perception[0] += time.thread_time() - c0
sa._perceive = timed_perceive
from surfalign.cli import main
c0, t0 = time.process_time(), time.perf_counter()
imports = c0 - start
rc = main(sys.argv[1:])
cpu, wall = time.process_time() - c0, time.perf_counter() - t0
print(json.dumps({"rc": rc, "wall": wall, "cpu": cpu, "import_cpu": imports,
                  "worker_cpu": sorted(workers.values(), reverse=True),
                  "perception_cpu": perception[0]}))
"""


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
        cpu = {f"cpu_{k}": v for k, v in p.cpu_seconds.items()}
        # the reading's CPU: the whole process's minus the stages' (one thread here)
        cpu["cpu_perception"] += max(0.0, time.process_time() - c0
                                     - sum(p.cpu_seconds.values()))
        cpu["cpu_total"] = sum(cpu[f"cpu_{k}"] for k in STAGES)
        rows.append({"name": path.stem, "n_atoms": p.molecule.n_atoms,
                     "n_points": p.n_points, "nn_distance_cv": p.prepared.nn_distance_cv,
                     **s, **cpu})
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
            proc = subprocess.run([*command, *align_command(reference, probes, threads, out)],
                                  capture_output=True, text=True)
            times.append(time.perf_counter() - t0)
            after = resource.getrusage(resource.RUSAGE_CHILDREN)
            cpu.append(after.ru_utime - before.ru_utime + after.ru_stime - before.ru_stime)
            if proc.returncode not in (0, 1):
                raise RuntimeError(f"surfalign align failed: {proc.stderr.strip()}")
    return median(times), median(cpu)


def align_command(reference, probes, threads: int, out) -> list:
    return ["align", str(reference), *map(str, probes), "--threads", str(threads),
            "--json", str(out), "--quiet"]


def parallel_profile(reference, probes, threads: int) -> dict:
    """CPU seconds of the pool's workers, of the rest and of the perception in one
    in-process run of `surfalign align` (PROFILE_CHILD)."""
    import json
    with tempfile.TemporaryDirectory() as tmp:
        proc = subprocess.run([sys.executable, "-c", PROFILE_CHILD,
                               *align_command(reference, probes, threads,
                                              Path(tmp) / "align.json")],
                              capture_output=True, text=True)
    if proc.returncode != 0:
        raise RuntimeError(f"profiled surfalign align failed: {proc.stderr.strip()}")
    r = json.loads(proc.stdout.strip().splitlines()[-1])
    r["outside_pool_cpu"] = max(0.0, r["cpu"] - sum(r["worker_cpu"]))
    return r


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
    parser.add_argument("--limit", type=int, default=None,
                        help="first N ligands only (default all 486)")
    parser.add_argument("--probes", type=int, default=100,
                        help="probes aligned onto the reference (default 100)")
    parser.add_argument("--repeats", type=int, default=3,
                        help="runs of each timed align command (median)")
    parser.add_argument("--quick", action="store_true",
                        help="100 ligands, 30 probes, 1 repeat (a check, not the figures)")
    parser.add_argument("--json", default="bench_prepare.json")
    args = parser.parse_args(argv)
    if args.quick:
        args.limit, args.probes, args.repeats = args.limit or 100, min(args.probes, 30), 1
    if not CCDC.exists():
        print(f"needs {CCDC} (the shared data set)", file=sys.stderr)
        return 2
    paths = sorted(CCDC.glob("*.mol2"))
    reference, probes = paths[0], paths[1:1 + args.probes]

    # 2 and 3 first, on every core the process may use: the command lines.
    wall, cpu_seconds, profile = {}, {}, {}
    for n in (1, 2):
        wall[f"surfalign_threads_{n}"], cpu_seconds[f"surfalign_threads_{n}"] = \
            surfalign_align_wall(reference, probes, n, args.repeats)
    for n in (1, 2):
        profile[f"threads_{n}"] = parallel_profile(reference, probes, n)
    p2 = profile["threads_2"]
    # What two free cores would make of the two-thread run's CPU times: the imports and
    # the work outside the pool run alone, then the busiest worker (or the GIL-held
    # perception, if that is more); on one core all of it runs one after another.
    serial = p2["import_cpu"] + p2["outside_pool_cpu"]
    bound = serial + max(max(p2["worker_cpu"], default=0.0), p2["perception_cpu"])
    profile["speedup_two_free_cores"] = (p2["import_cpu"] + p2["cpu"]) / bound
    profile["fraction_outside_pool"] = serial / (p2["import_cpu"] + p2["cpu"])
    cpu = pin_to_one_cpu()
    wall["rdshapealign"] = rdshape_wall(reference, probes, args.repeats)
    speedup = wall["surfalign_threads_1"] / wall["surfalign_threads_2"]

    # 1, pinned to one core.
    rows = prepare_stages(paths[:args.limit] if args.limit else paths)
    ok = [r for r in rows if "error" not in r]
    keys = (*STAGES, "total", *(f"cpu_{k}" for k in (*STAGES, "total")))
    medians = {k: median([r[k] for r in ok]) for k in keys}
    medians["nn_distance_cv"] = median([r["nn_distance_cv"] for r in ok])

    print(f"preparation per CCDC ligand, one core (cpu {cpu}), {len(ok)} of {len(rows)}:")
    print(f"{'stage':<12} {'wall ms':>9} {'CPU ms':>9}")
    for k in (*STAGES, "total"):
        print(f"{k:<12} {ms(medians[k]):>9} {ms(medians['cpu_' + k]):>9}")
    met = medians["cpu_total"] * 1000 <= GOAL_MS
    print(f"goal         {GOAL_MS:9.1f} {GOAL_MS:9.1f}  (CPU: {'met' if met else 'not met'}; "
          f"wall on a loaded machine is the CPU time stretched by the load)")
    print(f"points: nearest-neighbour distance CV, median {medians['nn_distance_cv']:.4f}")
    print()
    print(f"1 reference x {len(probes)} probes, wall seconds (median of {args.repeats}):")
    print(f"  surfalign align --threads 1   {wall['surfalign_threads_1']:8.2f}"
          f"   (CPU {cpu_seconds['surfalign_threads_1']:.2f})")
    print(f"  surfalign align --threads 2   {wall['surfalign_threads_2']:8.2f}"
          f"   (CPU {cpu_seconds['surfalign_threads_2']:.2f})"
          f"   speed-up {speedup:.2f}x (goal {SPEEDUP_GOAL}x)")
    print(f"  rdShapeAlign prepare + align  {wall['rdshapealign']:8.2f}   (one core)")
    print("parallel profile (CPU seconds, in-process runs; independent of the load):")
    for n in (1, 2):
        r = profile[f"threads_{n}"]
        print(f"  --threads {n}: imports {r['import_cpu']:.2f}, then {r['cpu']:.2f}: workers "
              f"{' + '.join(f'{w:.2f}' for w in r['worker_cpu'])}, outside the pool "
              f"{r['outside_pool_cpu']:.2f}, perception (holds the GIL) "
              f"{r['perception_cpu']:.2f}; wall {r['wall']:.2f}")
    sp = profile["speedup_two_free_cores"]
    print(f"  imports and work outside the pool {100 * profile['fraction_outside_pool']:.1f} % "
          f"of the two-thread run's CPU; speed-up on two free cores these allow: "
          f"{sp:.2f}x (goal {SPEEDUP_GOAL}x)")
    failed = [r for r in rows if "error" in r]
    for r in failed:
        print(f"  failed: {r['name']}: {r['error']}")
    write_json(args.json, {
        "benchmark": "prepare", "machine": machine(), "versions": versions(),
        "options": surfalign.prepare_defaults(), "quick": args.quick,
        "cpu": cpu, "goal_ms": GOAL_MS, "speedup_goal": SPEEDUP_GOAL,
        "median_seconds": medians, "goal_met_cpu": met,
        "n_ligands": len(rows), "n_failed": len(failed),
        "align": {**wall, "speedup": speedup, "repeats": args.repeats,
                  "cpu_seconds": cpu_seconds, "reference": reference.name,
                  "n_probes": len(probes), "nproc": os.cpu_count(),
                  "parallel_profile": profile},
        "rows": rows,
    })
    print(f"\nwritten: {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
