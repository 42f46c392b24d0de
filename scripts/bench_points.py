#!/usr/bin/env python3
"""Benchmark of the points stage (Baum & Hege 2006, §2.1) against its baselines, in one run.

For the nine drugs of ../shared/data/ses_reference/molecules (SDF) and the 486 CCDC
crystal ligands (../shared/data/ccdc_protein_ligand_complexes_2025_ligands/ligands/*.mol2),
read with the package's reader (Bondi radii, hydrogens added where missing), it measures
per molecule:

- time: the SES mesh and each step of the points (setup, METIS partition, projection,
  relaxation; the engine's own clocks), median of --repeats runs;
- evenness: the coefficient of variation (CV) of the nearest-neighbour distances before
  relaxation, after it, and of farthest-point sampling (geodesic, the same mesh and N);
- the farthest-point start (init="farthest_point") against the METIS one: time and CV;
- the preparation's own points (what `surfalign align` uses: surfalign.prepare_defaults(),
  a farthest-point start, a tighter tolerance, a coarser mesh): mesh and points CPU
  time, CV, points on the exact SES and pose invariance;
- points on the exact SES: max |signed distance| of the points (ses_signed_distance);
- pose invariance: the molecule moved by a random rigid motion, its points moved back and
  matched to the original ones by nearest neighbour: same count, mean deviation;

and tipranavir at 2.0 and 1.0 Å spacing next to the paper's 139 and 559 points. The run
is pinned to one CPU (the preparation goal is per ligand on one core).

  python scripts/bench_points.py --json bench_out/points.json
  python scripts/bench_points.py --sample 50 --repeats 3     # quicker
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime
import os
import resource
import sys
import time
from pathlib import Path

import numpy as np

import surfalign
from surfalign import RecordError, read_molecules, ses_signed_distance, ses_surface
from surfalign.files import write_json
from surfalign.points import farthest_point_sample, uniform_points

# scripts/ is on sys.path when a script runs
from bench_common import (CCDC, DATA, REPO, machine, median, pin_to_one_cpu, random_motion,
                          versions)
DRUGS = DATA / "ses_reference" / "molecules"
PAPER_TIPRANAVIR = {2.0: 139, 1.0: 559}     # Fig. 2 of the paper
SES_TOLERANCE = 0.05                        # Å, points on the exact SES
POSE_TOLERANCE = 0.1                        # Å, mean deviation after a rigid motion
CV_GOAL = 0.07
STEPS = ("setup", "partition", "projection", "relaxation")


def matched_deviation(a: np.ndarray, b: np.ndarray) -> tuple:
    """(mean, max) distance from each point of a to its nearest point of b."""
    d2 = ((a[:, None, :] - b[None, :, :]) ** 2).sum(axis=2)
    d = np.sqrt(d2.min(axis=1))
    return float(d.mean()), float(d.max())


def load(paths) -> tuple:
    """(molecules, failures) of the files, via the package's reader."""
    molecules, failures = [], []
    for path in paths:
        for record in read_molecules(path):
            if isinstance(record, RecordError):
                failures.append({"name": record.name or Path(path).stem, "set": None,
                                 "error": str(record)})
            else:
                molecules.append(record)
    return molecules, failures


def bench_molecule(molecule, spacing: float, repeats: int, rng) -> dict:
    row = {"name": molecule.name, "source": os.path.relpath(molecule.source, REPO),
           "n_atoms": molecule.n_atoms}
    mesh_times, step_times = [], {k: [] for k in STEPS}
    mesh_cpu, points_cpu = [], []
    for _ in range(repeats):
        c0 = time.process_time()
        surface = ses_surface(molecule)
        c1 = time.process_time()
        pts = uniform_points(surface, spacing)
        c2 = time.process_time()
        mesh_times.append(surface.seconds)
        mesh_cpu.append(c1 - c0)
        points_cpu.append(c2 - c1)
        for k in STEPS:
            step_times[k].append(pts.step_seconds[k])
    row.update({"area": surface.area, "n_triangles": surface.n_triangles,
                "n_points": pts.n_points, "iterations": pts.iterations,
                "converged": pts.converged,
                "mesh_seconds": median(mesh_times),
                # CPU time of this process: what the steps cost when others share the core
                "mesh_cpu_seconds": median(mesh_cpu), "points_cpu_seconds": median(points_cpu),
                **{f"{k}_seconds": median(step_times[k]) for k in STEPS}})
    row["points_seconds"] = sum(row[f"{k}_seconds"] for k in STEPS)
    row["prepare_seconds"] = row["mesh_seconds"] + row["points_seconds"]
    row["prepare_cpu_seconds"] = row["mesh_cpu_seconds"] + row["points_cpu_seconds"]
    row.update({"cv_initial": pts.nn_distance_cv_initial, "cv": pts.nn_distance_cv,
                "nn_mean": pts.nn_distance_mean})
    fps = farthest_point_sample(surface, pts.n_points, geodesic=True)
    row["cv_farthest_point_sample"] = float(fps["nn_distance_cv"])
    # the farthest-point start, relaxed the same way
    fp_times = []
    for _ in range(repeats):
        fp = uniform_points(surface, spacing, init="farthest_point")
        fp_times.append(sum(fp.step_seconds[k] for k in STEPS))
    row.update({"fp_init_points_seconds": median(fp_times),
                "fp_init_partition_seconds": fp.step_seconds["partition"],
                "fp_init_cv": fp.nn_distance_cv, "fp_init_iterations": fp.iterations,
                "fp_init_n_points": fp.n_points})
    d = np.abs(ses_signed_distance(molecule, pts.positions))
    row["max_abs_ses_distance"] = float(d.max())
    # the preparation's points: its own mesh density and point options
    prep = surfalign.prepare_defaults()
    mesh_options = {"vertex_density": prep["vertex_density"]}
    point_options = {k: prep[k] for k in ("init", "tolerance", "over_relaxation")}
    mesh_cpu, points_cpu = [], []
    for _ in range(repeats):
        c0 = time.process_time()
        prep_surface = ses_surface(molecule, **mesh_options)
        c1 = time.process_time()
        pp = uniform_points(prep_surface, spacing, **point_options)
        mesh_cpu.append(c1 - c0)
        points_cpu.append(time.process_time() - c1)
    # pose invariance: move the molecule, build everything again, move the points back
    rotation, shift = random_motion(rng)
    moved = dataclasses.replace(molecule, xyz=np.ascontiguousarray(
        molecule.xyz @ rotation.T + shift))
    moved_pts = uniform_points(ses_surface(moved), spacing)
    back = (moved_pts.positions - shift) @ rotation
    row["pose_same_count"] = moved_pts.n_points == pts.n_points
    if moved_pts.n_points and pts.n_points:
        row["pose_mean_deviation"], row["pose_max_deviation"] = \
            matched_deviation(back, pts.positions)
    moved_pp = uniform_points(ses_surface(moved, **mesh_options), spacing, **point_options)
    row.update({"prep_mesh_cpu_seconds": median(mesh_cpu),
                "prep_points_cpu_seconds": median(points_cpu),
                "prep_cpu_seconds": median(mesh_cpu) + median(points_cpu),
                "prep_cv": pp.nn_distance_cv, "prep_n_points": pp.n_points,
                "prep_iterations": pp.iterations,
                "prep_max_abs_ses_distance": float(np.abs(ses_signed_distance(
                    molecule, pp.positions)).max()),
                "prep_pose_mean_deviation": matched_deviation(
                    (moved_pp.positions - shift) @ rotation, pp.positions)[0]
                if moved_pp.n_points == pp.n_points else None})
    return row


def summarise(rows) -> dict:
    ok = [r for r in rows if "error" not in r]
    s = {"molecules": len(rows), "failed": len(rows) - len(ok)}
    if not ok:
        return s
    for key in ("mesh_seconds", *(f"{k}_seconds" for k in STEPS), "points_seconds",
                "prepare_seconds", "mesh_cpu_seconds", "points_cpu_seconds",
                "prepare_cpu_seconds", "fp_init_points_seconds", "fp_init_partition_seconds",
                "cv_initial", "cv", "cv_farthest_point_sample", "fp_init_cv",
                "max_abs_ses_distance", "pose_mean_deviation", "iterations", "n_points",
                "area", "prep_mesh_cpu_seconds", "prep_points_cpu_seconds",
                "prep_cpu_seconds", "prep_cv", "prep_iterations",
                "prep_max_abs_ses_distance", "prep_pose_mean_deviation"):
        s[f"median_{key}"] = median([r.get(key) for r in ok if r.get(key) is not None])
    s["max_cv"] = max(r["cv"] for r in ok)
    s["prep_max_cv"] = max(r["prep_cv"] for r in ok)
    s["prep_fraction_cv_at_most_goal"] = sum(r["prep_cv"] <= CV_GOAL for r in ok) / len(ok)
    s["prep_max_abs_ses_distance"] = max(r["prep_max_abs_ses_distance"] for r in ok)
    s["prep_max_pose_mean_deviation"] = max(
        (r["prep_pose_mean_deviation"] for r in ok if r["prep_pose_mean_deviation"] is not None),
        default=None)
    s["prep_pose_count_differs"] = sum(r["prep_pose_mean_deviation"] is None for r in ok)
    s["fraction_cv_at_most_goal"] = sum(r["cv"] <= CV_GOAL for r in ok) / len(ok)
    s["fraction_cv_below_farthest_point"] = \
        sum(r["cv"] < r["cv_farthest_point_sample"] for r in ok) / len(ok)
    s["max_abs_ses_distance"] = max(r["max_abs_ses_distance"] for r in ok)
    s["max_pose_mean_deviation"] = max(r.get("pose_mean_deviation", np.inf) for r in ok)
    s["pose_count_differs"] = sum(not r["pose_same_count"] for r in ok)
    s["not_converged"] = sum(not r["converged"] for r in ok)
    return s


def tipranavir(spacings=(2.0, 1.0)) -> list:
    """Tipranavir at the paper's two spacings, with hydrogens (as in ses_reference) and
    with heavy atoms only (as a crystal structure has it)."""
    path = DRUGS / "tipranavir.sdf"
    if not path.exists():
        return []
    molecule = next(iter(read_molecules(path)))
    heavy = np.array([e != "H" for e in molecule.elements])
    out = []
    for atoms, keep in (("all atoms", np.ones_like(heavy)), ("heavy atoms", heavy)):
        surface = ses_surface(np.ascontiguousarray(molecule.xyz[keep]),
                              np.ascontiguousarray(molecule.radii[keep]))
        for d in spacings:
            pts = uniform_points(surface, d)
            out.append({"atoms": atoms, "n_atoms": int(keep.sum()), "spacing": d,
                        "n_points": pts.n_points, "paper_n_points": PAPER_TIPRANAVIR.get(d),
                        "area": surface.area, "point_density": pts.point_density,
                        # the area the paper's count implies at the same density
                        "paper_area_implied": PAPER_TIPRANAVIR[d] / pts.point_density,
                        "n_points_at_1_over_d2": round(surface.area / d ** 2),
                        "cv": pts.nn_distance_cv, "iterations": pts.iterations})
    return out


# ---- reporting ----------------------------------------------------------------------

def ms(v):
    return "-" if v is None else f"{1000 * v:7.1f}"


def f4(v):
    return "-" if v is None else f"{v:.4f}"


def print_rows(title, rows) -> None:
    print(f"\n{title}")
    head = (f"{'molecule':<22} {'area':>7} {'N':>4} {'it':>3} {'mesh':>7} {'part':>7} "
            f"{'proj':>7} {'relax':>7} {'setup':>7}  {'CV0':>5} {'CV':>5} {'FPS':>5} "
            f"{'FPinit':>6} {'FPms':>6}  {'|d|max':>6} {'pose':>6}")
    print(head)
    print("-" * len(head))
    for r in rows:
        if "error" in r:
            print(f"{r['name'][:22]:<22} failed: {r['error']}")
            continue
        print(f"{r['name'][:22]:<22} {r['area']:7.1f} {r['n_points']:4d} {r['iterations']:3d} "
              f"{ms(r['mesh_seconds'])} {ms(r['partition_seconds'])} "
              f"{ms(r['projection_seconds'])} {ms(r['relaxation_seconds'])} "
              f"{ms(r['setup_seconds'])}  {r['cv_initial']:.3f} {r['cv']:.3f} "
              f"{r['cv_farthest_point_sample']:.3f} {r['fp_init_cv']:6.3f} "
              f"{1000 * r['fp_init_points_seconds']:6.1f}  {r['max_abs_ses_distance']:6.3f} "
              f"{f4(r.get('pose_mean_deviation')):>6}")


def print_summary(title, s) -> None:
    if s.get("molecules", 0) == s.get("failed", 0):
        print(f"\n{title}: no molecule done")
        return
    print(f"\n{title}: {s['molecules']} molecules, {s['failed']} failed, "
          f"median {s['median_n_points']:.0f} points on {s['median_area']:.0f} Å², "
          f"median {s['median_iterations']:.0f} relaxation steps, "
          f"{s['not_converged']} not converged")
    total = s["median_prepare_seconds"]
    print(f"  median time per molecule (ms):  mesh {ms(s['median_mesh_seconds']).strip()}"
          f" | points {ms(s['median_points_seconds']).strip()} = setup "
          f"{ms(s['median_setup_seconds']).strip()} + partition "
          f"{ms(s['median_partition_seconds']).strip()} + projection "
          f"{ms(s['median_projection_seconds']).strip()} + relaxation "
          f"{ms(s['median_relaxation_seconds']).strip()} | mesh + points "
          f"{ms(total).strip()} (goal 50)")
    print(f"  median CPU time per molecule (ms): mesh {ms(s['median_mesh_cpu_seconds']).strip()}"
          f" | points {ms(s['median_points_cpu_seconds']).strip()} | mesh + points "
          f"{ms(s['median_prepare_cpu_seconds']).strip()} (wall above includes waiting for "
          f"the CPU when others use it)")
    print(f"  NN distance CV (median):  before relaxation {s['median_cv_initial']:.3f}, "
          f"after {s['median_cv']:.3f}, farthest-point sampling {s['median_cv_farthest_point_sample']:.3f}"
          f"; max after {s['max_cv']:.3f}; <= {CV_GOAL}: "
          f"{100 * s['fraction_cv_at_most_goal']:.1f} %; below farthest-point: "
          f"{100 * s['fraction_cv_below_farthest_point']:.1f} %")
    print(f"  start from farthest points instead of METIS (median): points "
          f"{ms(s['median_fp_init_points_seconds']).strip()} ms (its sample "
          f"{ms(s['median_fp_init_partition_seconds']).strip()} ms vs METIS "
          f"{ms(s['median_partition_seconds']).strip()} ms), CV {s['median_fp_init_cv']:.3f}"
          f" vs {s['median_cv']:.3f}")
    prep = surfalign.prepare_defaults()
    print(f"  the preparation's points (init {prep['init']}, tolerance {prep['tolerance']}, "
          f"mesh {prep['vertex_density']:g} per Å²; median): CPU mesh "
          f"{ms(s['median_prep_mesh_cpu_seconds']).strip()} + points "
          f"{ms(s['median_prep_points_cpu_seconds']).strip()} = "
          f"{ms(s['median_prep_cpu_seconds']).strip()} ms; CV {s['median_prep_cv']:.3f} "
          f"(max {s['prep_max_cv']:.3f}, <= {CV_GOAL}: "
          f"{100 * s['prep_fraction_cv_at_most_goal']:.1f} %); max |SES distance| "
          f"{s['prep_max_abs_ses_distance']:.4f} Å; pose deviation median "
          f"{s['median_prep_pose_mean_deviation']:.4f} Å, max "
          f"{s['prep_max_pose_mean_deviation']:.4f} Å, count differs for "
          f"{s['prep_pose_count_differs']}")
    print(f"  points on the exact SES: max |signed distance| {s['max_abs_ses_distance']:.4f} Å"
          f" (median {s['median_max_abs_ses_distance']:.4f}; limit {SES_TOLERANCE})")
    print(f"  pose invariance (random rigid motion): mean deviation median "
          f"{s['median_pose_mean_deviation']:.4f} Å, max {s['max_pose_mean_deviation']:.4f} Å "
          f"(limit {POSE_TOLERANCE}); point count differs for {s['pose_count_differs']}")


def print_outliers(rows) -> None:
    """The molecules beyond the limits, by file, worst first."""
    ok = [r for r in rows if "error" not in r]
    checks = (("NN distance CV >", CV_GOAL, "cv"),
              ("max |SES distance| >", SES_TOLERANCE, "max_abs_ses_distance"),
              ("pose mean deviation >", POSE_TOLERANCE, "pose_mean_deviation"))
    for label, limit, key in checks:
        over = sorted((r for r in ok if r.get(key, 0.0) > limit), key=lambda r: -r[key])
        if over:
            listed = ", ".join(f"{Path(r['source']).stem} {r[key]:.3f}" for r in over[:12])
            more = f" and {len(over) - 12} more" if len(over) > 12 else ""
            print(f"    {label} {limit}: {len(over)}: {listed}{more}")


def print_tipranavir(rows) -> None:
    if not rows:
        return
    print("\ntipranavir (paper, Fig. 2: 139 points at ~2.0 Å, 559 at ~1.0 Å)")
    for r in rows:
        print(f"  {r['atoms']} ({r['n_atoms']}), spacing {r['spacing']:.1f} Å: "
              f"{r['n_points']} points (paper "
              f"{r['paper_n_points']}) on {r['area']:.1f} Å² at {r['point_density']:.4f} "
              f"points/Å²; the paper's count at this density implies "
              f"{r['paper_area_implied']:.0f} Å²; area/d² would give "
              f"{r['n_points_at_1_over_d2']}; CV {r['cv']:.3f} after {r['iterations']} steps")


# ---- environment --------------------------------------------------------------------


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter,
                                     epilog="example:\n  python scripts/bench_points.py "
                                            "--sample 100 --json bench_out/points.json")
    parser.add_argument("--sample", type=int, default=0, metavar="N",
                        help="only N of the CCDC ligands, evenly spread over the sorted "
                             "list (default: all)")
    parser.add_argument("--no-ccdc", action="store_true", help="only the nine drugs")
    parser.add_argument("--repeats", type=int, default=1, metavar="K",
                        help="time each molecule K times and take the median (default 1)")
    parser.add_argument("--spacing", type=float, default=2.0, metavar="D",
                        help="point spacing in Å (default 2.0)")
    parser.add_argument("--all-cpus", action="store_true",
                        help="do not pin the run to one CPU")
    parser.add_argument("--seed", type=int, default=2006, help="of the random motions")
    parser.add_argument("--max-memory-gb", type=float, default=8.0, metavar="G",
                        help="address-space limit of this process (default 8): a few CCDC "
                             "ligands make the mesher allocate without bound, and this "
                             "turns that into a counted failure instead of the OOM killer")
    parser.add_argument("--json", metavar="OUT", help="write everything as JSON to OUT")
    args = parser.parse_args(argv)
    if not DRUGS.is_dir():
        print(f"needs the shared data ../shared/data/ses_reference (looked in {DATA})",
              file=sys.stderr)
        return 2
    if args.max_memory_gb > 0:
        _, hard = resource.getrlimit(resource.RLIMIT_AS)
        limit = int(args.max_memory_gb * 2 ** 30)
        resource.setrlimit(resource.RLIMIT_AS,
                           (limit if hard == resource.RLIM_INFINITY else min(limit, hard), hard))
    cpu = None if args.all_cpus else pin_to_one_cpu()
    rng = np.random.default_rng(args.seed)
    sets = {"drugs": sorted(p for p in DRUGS.glob("*.sdf"))}
    if not args.no_ccdc:
        ligands = sorted(CCDC.glob("*.mol2"))
        if not ligands:
            print(f"note: no CCDC ligands in {CCDC}; only the drugs", file=sys.stderr)
        if args.sample and 0 < args.sample < len(ligands):
            idx = np.linspace(0, len(ligands) - 1, args.sample).round().astype(int)
            ligands = [ligands[i] for i in sorted(set(idx))]
        sets["ccdc"] = ligands
    started = time.perf_counter()
    results = {}
    for name, paths in sets.items():
        molecules, failures = load(paths)
        rows = []
        for i, molecule in enumerate(molecules):
            if sys.stderr.isatty():
                print(f"\r\033[K{name} {i + 1}/{len(molecules)} {molecule.name}", end="",
                      file=sys.stderr, flush=True)
            elif i % 50 == 0:
                print(f"{name} {i + 1}/{len(molecules)} {molecule.name}", file=sys.stderr,
                      flush=True)
            try:
                rows.append(bench_molecule(molecule, args.spacing, args.repeats, rng))
            except (ValueError, RuntimeError) as e:
                rows.append({"name": molecule.name, "error": " ".join(str(e).split())})
            except MemoryError:
                rows.append({"name": molecule.name, "error": "out of memory (more than "
                             f"--max-memory-gb {args.max_memory_gb:g})"})
        if sys.stderr.isatty():
            print("\r\033[K", end="", file=sys.stderr)
        for f in failures:
            rows.append({"name": f["name"], "error": f["error"]})
        results[name] = {"rows": rows, "summary": summarise(rows)}
    tip = tipranavir()
    elapsed = time.perf_counter() - started

    print(f"surfalign {surfalign.__version__} points benchmark, spacing {args.spacing} Å, "
          f"{args.repeats} repeat(s), {'CPU ' + str(cpu) if cpu is not None else 'all CPUs'}"
          f"; {machine()['cpu']}")
    print("times in ms (engine clocks); CV0/CV: nearest-neighbour distance CV before/after "
          "relaxation; FPS: farthest-point sampling with the same N; FPinit: CV when "
          "starting from farthest points, FPms its points time; |d|max: max distance of "
          "a point to the exact SES (Å); pose: mean deviation after a rigid motion (Å)")
    print_rows("nine drugs (ses_reference)", results["drugs"]["rows"])
    print_summary("nine drugs", results["drugs"]["summary"])
    if "ccdc" in results:
        failed = [r for r in results["ccdc"]["rows"] if "error" in r]
        for r in failed:
            print(f"  failed: {r['name']}: {r['error']}")
        print_summary("CCDC ligands", results["ccdc"]["summary"])
        print_outliers(results["ccdc"]["rows"])
    print_tipranavir(tip)
    print(f"\n{elapsed:.0f} s in all")
    if args.json:
        write_json(args.json, {
            "date": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
            "machine": machine(), "cpu_pinned": cpu, "versions": versions(),
            "parameters": {"spacing": args.spacing, "repeats": args.repeats,
                           "sample": args.sample, "seed": args.seed,
                           "probe_radius": 1.4, "vertex_density": 20.0},
            "sets": results, "tipranavir": tip, "seconds": elapsed})
        print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
