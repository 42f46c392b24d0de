#!/usr/bin/env python3
"""Would a typed-atom overlap term rank surfalign's poses better? An offline test of the
final score (README, "Ranking": a negative result).

The term: the volume term's Gaussians on the heavy atoms (the engine's own pair overlap,
_engine.gaussian_pair_overlap; docs/method.md §6), but a pair of atoms overlaps only
when both have the same type; Tanimoto O_PR / (O_PP + O_RR − O_PR). Untyped it is the
engine's volume term, which the script checks on every pose the engine scored. For each pair of
bench_align.py's sets (the same cases, seeds and random poses: bench_align.set_cases),
the engine's top 5 poses are reordered by (2·similarity + w·S_typed) / (2 + w) and
rank 1's success is counted; DUD-E FABP4 (bench_align's dude molecules) gets the ROC
AUC and EF1 % of each molecule's best reordered pose. The candidates stay the engine's:
only the ranking changes.

    .venv/bin/python scripts/rerank_typed_atoms.py --cache build/bench_cache
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

import numpy as np
from rdkit import Chem

sys.path.insert(0, str(Path(__file__).resolve().parent))
import bench_align as B  # noqa: E402
from bench_common import enrichment, roc_auc  # noqa: E402

import surfalign  # noqa: E402
from surfalign import _engine, apply_transform  # noqa: E402

WEIGHTS = (0.5, 1.0, 2.0)
TYPINGS = ("element", "element + aromatic", "element + aromatic + donor + acceptor",
           "the starts' pharmacophore typing")
_PT = Chem.GetPeriodicTable()


def overlap(xa, ta, xb, tb) -> float:
    d2 = ((xa[:, None, :] - xb[None, :, :]) ** 2).sum(-1)
    g = _engine.gaussian_pair_overlap(np.ascontiguousarray(d2.ravel())).reshape(d2.shape)
    if ta is not None:
        g = g * (ta[:, None] == tb[None, :])
    return float(g.sum())


def types(prep) -> dict:
    heavy = np.asarray(prep.heavy_atoms)
    z = np.array([_PT.GetAtomicNumber(prep.molecule.elements[i]) for i in heavy])
    flags = np.asarray(prep.atoms.flags)[heavy]
    aromatic, donor, acceptor = (flags & 16) > 0, (flags & 1) > 0, (flags & 2) > 0
    return {None: None, "element": z, "element + aromatic": z + 256 * aromatic,
            "element + aromatic + donor + acceptor":
                z + 256 * aromatic + 512 * donor + 1024 * acceptor,
            "the starts' pharmacophore typing": np.asarray(prep.atom_type)}


def tanimotos(ref, probe, transform) -> dict:
    xr = np.asarray(ref.molecule.xyz)[np.asarray(ref.heavy_atoms)]
    xp = np.asarray(probe.molecule.xyz)[np.asarray(probe.heavy_atoms)]
    xp = apply_transform(transform, xp)
    tr, tp = types(ref), types(probe)
    out = {}
    for k in tr:
        orr, opp = overlap(xr, tr[k], xr, tr[k]), overlap(xp, tp[k], xp, tp[k])
        opr = overlap(xr, tr[k], xp, tp[k])
        out[k] = min(1.0, max(0.0, opr / max(1e-12, orr + opp - opr)))
    return out


def key(typing, w):
    if typing is None:
        return lambda pose: (pose["similarity"], -pose["rank"])
    return lambda pose: ((2 * pose["similarity"] + w * pose["typed"][typing]) / (2 + w)
                         * (pose["similarity"] > 0), -pose["rank"])


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--sets", default="conformers,pka,partial_all,fragments")
    p.add_argument("--seed", type=int, default=20260822, help="as bench_align.py's")
    p.add_argument("--decoys", type=int, default=500, help="DUD-E decoys (0: no DUD-E)")
    p.add_argument("--cache", metavar="DIR", help="bench_align.py's surface cache")
    args = p.parse_args(argv)
    surf = B.SurfalignTool({}, 2.0, args.cache)
    ligands = B.pka_ligands()
    scratch = tempfile.TemporaryDirectory()
    poses = {}                  # set -> [[pose dict of each top-5 pose] per pair]
    worst = 0.0
    for name in args.sets.split(","):
        rng = np.random.default_rng([args.seed, B.hash_key(name)])
        cases = B.set_cases(name, ligands, rng, seed=args.seed, n_pairs=120, n_ligands=50,
                            n_fragments=100, scratch=scratch.name)
        poses[name] = []
        for case in cases:
            aligned, _, _, alignments = surf.run(case, B.probe_pose(case, args.seed))
            ref = surf.reference(case)
            pair = []
            for a, mol in zip(alignments, aligned):
                t = tanimotos(ref, a.probe, a.transform)
                if a.similarity > 0:    # a pose the engine gave a final score
                    worst = max(worst, abs(t[None] - a.volume_similarity))
                pair.append({"rank": a.rank, "similarity": a.similarity, "typed": t,
                             "success": B.heavy_rmsd(mol, case.truth) - case.offset
                             <= case.threshold})
            poses[name].append(pair)
        print(f"{name}: {len(cases)} pairs", file=sys.stderr, flush=True)
    dude = []                   # (active, [pose dicts])
    if args.decoys:
        rng = np.random.default_rng([args.seed, B.hash_key("dude")])
        crystal, mols = B.dude_molecules(rng, args.decoys)
        ref = surf._prepared("ref/dude/crystal", crystal)
        aligner = surfalign.Aligner(ref, top=B.POSE_TOP)
        for mname, mol, active in mols:
            probe = surf._prepared(f"probe/dude/{mname}", mol)
            dude.append((bool(active), [{"rank": a.rank, "similarity": a.similarity,
                                         "typed": tanimotos(ref, probe, a.transform)}
                                        for a in aligner.align(probe)]))
    print(f"largest |untyped term - engine's volume_similarity| over scored poses: "
          f"{worst:.1e}")
    names = list(poses)
    print("| typing, weight w | " + " | ".join(names)
          + (" | DUD-E AUC / EF1 % |" if dude else " |"))
    print("|---" * (len(names) + 1 + bool(dude)) + "|")
    rows = [("none (the final score)", None, 0.0)] + \
        [(f"{t}, w {w:g}", t, w) for t in TYPINGS for w in WEIGHTS]
    for label, typing, w in rows:
        cells = []
        for name in names:
            pairs = poses[name]
            hits = sum(max(pair, key=key(typing, w))["success"] for pair in pairs if pair)
            cells.append(f"{hits / len(pairs):.2f}")
        if dude:
            scores = [max((key(typing, w)(pose)[0] for pose in ps), default=0.0)
                      for _, ps in dude]
            actives = [a for a, _ in dude]
            cells.append(f"{roc_auc(scores, actives):.3f} / "
                         f"{enrichment(scores, actives, 0.01):.1f}")
        print(f"| {label} | " + " | ".join(cells) + " |")
    best = [f"{np.mean([any(p['success'] for p in pair) for pair in poses[n]]):.2f}"
            for n in names]
    print("| best of the top 5 | " + " | ".join(best) + (" | |" if dude else " |"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
