#!/usr/bin/env python3
"""Multiple alignment (`surfalign.multi`) against pairwise alignment to the same pivot,
peers in the same run.

Every molecule of a set is first put in its own random rigid pose (bench_common's
random_motion, seeded per set and molecule), so nothing starts from the answer. The
multiple alignment puts them in one frame, the pivot's; that frame is mapped onto the
crystal (or modelled) frame by the pivot's own crystal pose, and each other molecule's
heavy-atom, symmetry-aware RMSD to its crystal pose (rdMolAlign.CalcRMS without
fitting, as scripts/bench_align.py measures) says whether it was placed (< 2 Å). The
same molecules in the same random poses are aligned pairwise onto the same pivot by
(a) surfalign.align (rank 1), (b) rdShapeAlign shape only and with colour, and
(c) Open3DAlign (MMFF typing); the same mapping. The pivot itself is not counted.

Sets (../shared/data, relative to the repository):
  pka   the 13 PKA crystal ligands (rdkit_testdata_alignment)
  bzr   the 10 benzodiazepine-receptor ligands, against their pharmacophore overlay
  fep   FEP+ congeneric series (bench_align.FEP_SERIES), modelled poses
For bzr and fep also the common regions against the shared core: the maximum common
substructure of the set (RDKit rdFMCS, rings complete, 10 s timeout); per molecule the
fraction of its core heavy atoms under its points that match pivot points of full
support (every molecule matches them; a heavy atom counts when it or one of its
hydrogens is the nearest atom of such a point), averaged.
Cost (--cost): wall time of `multi` on N = 10, 50, 200 CCDC ligands (a seeded sample),
preparation and alignment apart.

    .venv/bin/python scripts/bench_multi.py --json bench_multi.json
    .venv/bin/python scripts/bench_multi.py --sets pka --no-cost
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import sys
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np
from rdkit import Chem, RDLogger, rdBase
from rdkit.Chem import rdFMCS, rdMolAlign, rdShapeAlign

import surfalign
from surfalign.files import write_json

from bench_align import (BZR, FEP, FEP_SERIES, PKA, ccdc_ligands, hash_key, heavy_rmsd,
                         random_pose, read)
from bench_common import DATA, machine, median, versions

RDLogger.DisableLog("rdApp.*")

ALL_SETS = ("pka", "bzr", "fep")
TOOLS = ("multi", "surfalign", "shape", "color", "o3a")
LABELS = {"multi": "surfalign multi", "surfalign": "surfalign pairwise",
          "shape": "rdShapeAlign shape", "color": "rdShapeAlign colour", "o3a": "Open3DAlign"}
THRESHOLD = 2.0
COST_SIZES = (10, 50, 200)


def unique_by_name(ligands):
    seen, out = set(), []
    for name, mol in ligands:
        if name not in seen:
            seen.add(name)
            out.append((name, mol))
    return out


def moved_set(ligands, seed, set_name):
    return [random_pose(mol, np.random.default_rng([seed, hash_key(f"{set_name}/{name}")]))
            for name, mol in ligands]


def frame_map(moved_pivot, truth_pivot) -> np.ndarray:
    """The rigid transform taking the pivot's given (moved) pose onto its crystal pose."""
    a = truth_pivot.GetConformer().GetPositions()
    b = moved_pivot.GetConformer().GetPositions()
    return surfalign._engine.kabsch(np.ascontiguousarray(a), np.ascontiguousarray(b))


def moved_mol(mol, t):
    out = Chem.Mol(mol)
    conf = out.GetConformer()
    xyz = surfalign.apply_transform(t, conf.GetPositions())
    from rdkit.Geometry import Point3D
    for i, p in enumerate(xyz):
        conf.SetAtomPosition(i, Point3D(*map(float, p)))
    return out


def core_atoms(ligands, timeout):
    """Per molecule its heavy atoms in the set's MCS (empty when none is found)."""
    heavy = [Chem.RemoveHs(m) for _, m in ligands]
    mcs = rdFMCS.FindMCS(heavy, timeout=timeout, ringMatchesRingOnly=True,
                         completeRingsOnly=True)
    query = Chem.MolFromSmarts(mcs.smartsString) if mcs.numAtoms else None
    out = []
    for _, mol in ligands:
        match = mol.GetSubstructMatch(query) if query is not None else ()
        out.append(set(match))
    return out, {"atoms": mcs.numAtoms, "bonds": mcs.numBonds, "smarts": mcs.smartsString,
                 "timed_out": bool(mcs.canceled)}


def _atoms_under(mol, atoms) -> set:
    """Heavy atoms among `atoms` or bonded to a hydrogen among them."""
    out = set()
    for a in atoms:
        atom = mol.GetAtomWithIdx(int(a))
        if atom.GetAtomicNum() == 1:
            out.update(n.GetIdx() for n in atom.GetNeighbors())
        else:
            out.add(int(a))
    return out


def core_coverage(result, cores, support: float = 1.0) -> tuple:
    """Per molecule: the fraction of its core heavy atoms under its points matched to
    full-support pivot points; and the same among the core atoms that have a surface
    point at all (a core atom buried under its substituents has none)."""
    full = result.point_support >= support - 1e-9
    all_atoms, exposed = [], []
    for m, core in zip(result.molecules, cores):
        if not core:
            continue
        mol = m.prepared.molecule.mol
        nearest = np.asarray(m.prepared.nearest_atom)
        pairs = m.matched
        points = pairs[full[pairs[:, 0]], 1] if len(pairs) else []
        covered = _atoms_under(mol, nearest[points])
        on_surface = core & _atoms_under(mol, nearest)
        all_atoms.append(len(core & covered) / len(core))
        if on_surface:
            exposed.append(len(on_surface & covered) / len(on_surface))
    return all_atoms, exposed


def run_set(name, ligands, seed, threads, tools, mcs_timeout, all_pivots=False):
    moved = moved_set(ligands, seed, name)
    t0 = time.perf_counter()
    prepared = surfalign.prepare_many(moved, threads=threads, keep_surface=False)
    t_prepare = time.perf_counter() - t0
    record = placements(ligands, moved, prepared, threads, tools, "auto")
    record["seconds_prepare"] = round(t_prepare, 2)
    if all_pivots:
        # every molecule as the pivot in turn: the comparison not hanging on one choice
        per = [placements(ligands, moved, prepared, threads, tools, k)
               for k in range(len(ligands))]
        record["all_pivots"] = {
            t: {"mean_success": float(np.mean([r["tools"][t]["success"] for r in per])),
                "placed": int(sum(r["tools"][t]["placed"] for r in per)),
                "cases": int(sum(len(r["tools"][t]["rmsd"]) for r in per)),
                "per_pivot": [r["tools"][t]["placed"] for r in per]} for t in tools}
    if name != "pka":
        cores, mcs = core_atoms(ligands, mcs_timeout)
        result = record.pop("_result")
        cover, exposed = core_coverage(result, cores)
        at_min = core_coverage(result, cores, result.parameters["min_support"])[0]
        record["core"] = {**mcs, "coverage_mean": float(np.mean(cover)) if cover else None,
                          "coverage_median": median(cover),
                          "exposed_coverage_mean": float(np.mean(exposed)) if exposed else None,
                          "coverage_min_support_mean": float(np.mean(at_min)) if at_min else None,
                          "coverage": [round(c, 3) for c in cover]}
    return record


def placements(ligands, moved, prepared, threads, tools, pivot):
    """Each tool's RMSDs to the crystal poses of the molecules other than the pivot, the
    common frame mapped onto the crystal frame through the pivot."""
    truths = [m for _, m in ligands]
    t0 = time.perf_counter()
    result = surfalign.multi(prepared, threads=threads, pivot=pivot)
    t_multi = time.perf_counter() - t0
    p = result.pivot
    to_truth = frame_map(moved[p], truths[p])
    others = [m for m in range(len(ligands)) if m != p]
    rmsd = {t: [] for t in tools}
    seconds = {t: 0.0 for t in tools}
    seconds["multi"] = t_multi
    for m in others:
        truth = truths[m]
        if "multi" in tools:
            rmsd["multi"].append(heavy_rmsd(moved_mol(result.molecules[m].aligned_mol(),
                                                      to_truth), truth))
        if "surfalign" in tools:
            t1 = time.perf_counter()
            poses = surfalign.align(prepared[p], prepared[m])
            seconds["surfalign"] += time.perf_counter() - t1
            rmsd["surfalign"].append(heavy_rmsd(moved_mol(poses[0].aligned_mol(), to_truth),
                                                truth) if poses else float("inf"))
        for tool in ("shape", "color"):
            if tool in tools:
                probe = Chem.Mol(moved[m])
                t1 = time.perf_counter()
                if tool == "color":
                    rdShapeAlign.AlignMol(moved[p], probe, useColors=True, opt_param=0.5)
                else:
                    rdShapeAlign.AlignMol(moved[p], probe, useColors=False, opt_param=1.0)
                seconds[tool] += time.perf_counter() - t1
                rmsd[tool].append(heavy_rmsd(moved_mol(probe, to_truth), truth))
        if "o3a" in tools:
            probe = Chem.Mol(moved[m])
            t1 = time.perf_counter()
            try:
                rdMolAlign.GetO3A(probe, moved[p]).Align()
                value = heavy_rmsd(moved_mol(probe, to_truth), truth)
            except Exception:       # noqa: BLE001 - MMFF typing can fail
                value = float("inf")
            seconds["o3a"] += time.perf_counter() - t1
            rmsd["o3a"].append(value)
    record = {
        "molecules": len(ligands), "pivot": ligands[p][0], "rounds": result.rounds,
        "converged": result.converged, "pairs_aligned": result.n_pairs,
        "tools": {t: {"success": float(np.mean([r < THRESHOLD for r in rmsd[t]])),
                      "placed": int(sum(r < THRESHOLD for r in rmsd[t])),
                      "median_rmsd": median(rmsd[t]),
                      "rmsd": [round(r, 3) for r in rmsd[t]],
                      "seconds": round(seconds[t], 2)} for t in tools},
        "regions": [{"points": len(g.pivot_points), "support": round(g.support, 3),
                     "area": round(g.area, 1)} for g in result.regions],
        "full_support_points": int((result.point_support >= 1 - 1e-9).sum()),
        "pivot_points": int(len(result.point_support)),
    }
    if pivot == "auto":
        record["_result"] = result
    return record


def cost(seed, threads, sizes):
    rng = np.random.default_rng([seed, hash_key("cost")])
    pool = ccdc_ligands(max(sizes), rng)
    out = []
    for n in sizes:
        mols = moved_set(pool[:n], seed, "cost")
        t0 = time.perf_counter()
        prepared = surfalign.prepare_many(mols, threads=threads, keep_surface=False)
        t_prepare = time.perf_counter() - t0
        good = [x for x in prepared if not isinstance(x, Exception)]
        t0 = time.perf_counter()
        result = surfalign.multi(good, threads=threads)
        t_align = time.perf_counter() - t0
        out.append({"n": len(good), "seconds_prepare": round(t_prepare, 1),
                    "seconds_multi": round(t_align, 1), "pairs_aligned": result.n_pairs,
                    "scheme": result.parameters["scheme"], "rounds": result.rounds,
                    "converged": result.converged})
        print(f"cost: N = {len(good)}: prepare {t_prepare:.0f} s, multi {t_align:.0f} s "
              f"({result.n_pairs} pairs, {result.rounds} rounds)", file=sys.stderr, flush=True)
    return out


def print_table(sets, tools):
    print(f"{'set':<16} {'N':>3} {'pivot':<14} " + " ".join(f"{LABELS[t]:>20}" for t in tools))
    for name, rec in sets.items():
        cells = " ".join(f"{rec['tools'][t]['success']:>14.2f} ({rec['tools'][t]['placed']:>2})"
                         .rjust(20) for t in tools)
        print(f"{name:<16} {rec['molecules']:>3} {rec['pivot'][:14]:<14} {cells}")
    for name, rec in sets.items():
        if "all_pivots" in rec:
            cells = " ".join(f"{rec['all_pivots'][t]['mean_success']:>14.2f}".rjust(20)
                             for t in tools)
            print(f"{name + ' (every pivot)':<35} {cells}")
    for name, rec in sets.items():
        if "core" in rec:
            print(f"{name}: core {rec['core']['atoms']} atoms; under full-support points "
                  f"{rec['core']['coverage_mean']:.2f} of them, "
                  f"{rec['core']['exposed_coverage_mean']:.2f} of those with a surface point, "
                  f"{rec['core']['coverage_min_support_mean']:.2f} under the regions "
                  "(means over the molecules)")


def earlier_cost(path: str) -> dict:
    """A --no-cost run written over a record keeps that record's cost stage, saying
    from which run it is: the time against N is the slow stage, run less often."""
    try:
        with open(path, encoding="utf-8") as f:
            before = json.load(f)
    except (OSError, ValueError):
        return {}
    if not before.get("cost"):
        return {}
    return {"cost": before["cost"],
            "cost_from": before.get("cost_from") or before.get("date", "an earlier run")}


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--sets", default=",".join(ALL_SETS))
    p.add_argument("--series", default=",".join(FEP_SERIES),
                   help="FEP+ series of the fep set (default bench_align.FEP_SERIES)")
    p.add_argument("--all-pivots", default="pka",
                   help="sets also measured with every molecule as the pivot in turn "
                        "(default pka)")
    p.add_argument("--no-cost", action="store_true", help="skip the time against N")
    p.add_argument("--cost-sizes", default=",".join(map(str, COST_SIZES)))
    p.add_argument("--threads", type=int, default=0, help="engine threads (0: every core)")
    p.add_argument("--seed", type=int, default=20260822)
    p.add_argument("--mcs-timeout", type=int, default=10, help="seconds for rdFMCS")
    p.add_argument("--json", metavar="FILE")
    args = p.parse_args(argv)
    if not PKA.exists():
        print(f"bench_multi: needs the shared data ({DATA}); not found", file=sys.stderr)
        return 2
    tools = TOOLS
    sets = {}
    t_start = time.time()
    for name in [s for s in args.sets.split(",") if s]:
        if name == "pka":
            groups = [("pka", read(PKA))]
        elif name == "bzr":
            groups = [("bzr", read(BZR))]
        elif name == "fep":
            groups = [(f"fep:{s}", unique_by_name(read(FEP / f"{s}_ligands.sdf")))
                      for s in args.series.split(",") if s]
        else:
            p.error(f"unknown set {name}")
        for label, ligands in groups:
            t0 = time.time()
            sets[label] = run_set(label, ligands, args.seed, args.threads, tools,
                                  args.mcs_timeout, all_pivots=label in args.all_pivots)
            sets[label].pop("_result", None)
            line = "  ".join(f"{t}={sets[label]['tools'][t]['success']:.2f}" for t in tools)
            print(f"{label}: {len(ligands)} molecules  {line}  ({time.time() - t0:.0f} s)",
                  file=sys.stderr, flush=True)
    costs = [] if args.no_cost else cost(args.seed, args.threads,
                                         [int(x) for x in args.cost_sizes.split(",")])
    print_table(sets, tools)
    for c in costs:
        print(f"N = {c['n']:>3}: prepare {c['seconds_prepare']:>6.1f} s, multi "
              f"{c['seconds_multi']:>6.1f} s ({c['scheme']}, {c['pairs_aligned']} pairs, "
              f"{c['rounds']} rounds)")
    if args.json:
        record = {"date": datetime.datetime.now().astimezone().isoformat(timespec="seconds"),
                  "machine": machine(),
                  "versions": {**versions(), "rdkit_build": rdBase.rdkitVersion},
                  "parameters": {"seed": args.seed, "threads": args.threads,
                                 "threshold_angstrom": THRESHOLD,
                                 "multi": surfalign.multi_defaults(),
                                 "fep_series": args.series.split(","),
                                 "rdshapealign_color": {"useColors": True, "opt_param": 0.5},
                                 "rdshapealign_shape": {"useColors": False, "opt_param": 1.0}},
                  "sets": sets, "cost": costs, "seconds": time.time() - t_start}
        if args.no_cost:
            record.update(earlier_cost(args.json))
        write_json(args.json, record)
        print(f"\nwritten: {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
