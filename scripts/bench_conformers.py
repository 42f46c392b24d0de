"""Conformer experiment: how the geometry and the charges of generated conformers move
DUD-E fabp4 enrichment, for surfalign and rdShapeAlign (shape, shape + colour), every
tool given the same conformers in the same run.

On every active molecule (47; 57 records) and a seeded sample of --decoys decoy molecules,
each molecule's first record (the one `surfalign prepare --conformers K` builds
conformers from), the arms are:

  dude           the record's own coordinates (DUD-E's conformer) and the
                 file's partial charges, as `surfalign prepare` of the mol2 reads them
  dude_gasteiger the same coordinates, Gasteiger charges (what generated conformers get
                 unless they keep the file's)
  etkdg          K seeded ETKDGv3 conformers (surfalign.conformers.generate_conformers,
                 minimize=False), Gasteiger charges
  etkdg_mmff     the same embedding relaxed by generate_conformers(minimize=True)
                 (MMFF94s without its Coulomb term, as OMEGA relaxes; UFF where MMFF94
                 has no parameters; counted; pruned again), Gasteiger charges
  etkdg_mmff94   the same embedding relaxed with plain MMFF94, Coulomb term included
                 (chem.minimize_conformers with variant MMFF94, coulomb on), Gasteiger
                 charges; not pruned
                 again after the relaxation (for K = 1 the same)
  etkdg_mmff_file  the relaxed conformers with the record's file charges (same atoms)
  etkdg_file     the unrelaxed conformers with the record's file charges

For each K of --k (the first K conformers of each molecule's ensemble of max(--k)) the
figures are ROC AUC, EF1 % and BEDROC(20) per tool, and surfalign's ROC AUC less
rdShapeAlign's with a paired-bootstrap 95 % interval (bench_common.auc_difference);
then each arm against the unrelaxed ETKDG arm of the same K, per tool, paired by
molecule (whether relaxing, or the file's charges, moves a tool's AUC).
The query is the crystal ligand as DUD-E gives it (its file charges). Libraries are
built in --work (default build/bench_conformers) and reused.

    python scripts/bench_conformers.py --decoys 600 --k 1,3 --json bench_out/conformers.json
"""

from __future__ import annotations

import argparse
import copy
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_common import (REPO, auc_difference, generated_or_left_out,  # noqa: E402
                          machine, say, versions)
from bench_screen import DUDE, dude_sample, enrichment_run  # noqa: E402

from surfalign.files import write_json  # noqa: E402
from surfalign.conformers import ConformerGroup, generate_conformers  # noqa: E402
from surfalign.library import (LibraryWriter, library_options,  # noqa: E402
                               options_fingerprint, prepare_groups)

ARMS = ("dude", "dude_gasteiger", "etkdg", "etkdg_mmff", "etkdg_mmff_file", "etkdg_file",
        "etkdg_mmff94")


def sample(n_decoys: int, seed: int) -> list:
    """[(is active, ConformerGroup)]: every active and bench_screen's seeded sample of
    decoys."""
    actives, _, decoys = dude_sample(n_decoys, seed)
    return [(True, g) for g in actives] + [(False, g) for g in decoys]


def molecule_key(g: ConformerGroup) -> tuple:
    """A molecule of the sample as the screen tells molecules apart: (its file's name,
    its first record's index). Not its name: DUD-E's fabp4 decoys hold ZINC01439760
    twice (records 247 and 250), two molecules whose ensembles a name would merge."""
    return (Path(g.source).name, g.index)


def hit_key(hit) -> tuple:
    """molecule_key of a molecule of an arm's library (its source is "ARM:FILE")."""
    return (hit.source.split(":", 1)[1], hit.index)


def left_out_keys(failed: list) -> set:
    """The molecule_keys of ensembles()'s `failed` ([file, index, name] each, as JSON
    keeps it)."""
    return {(source, index) for source, index, _ in failed}


def read_left_out(path: Path) -> list:
    """ensembles()'s `failed` as a run stored it beside its libraries; a SystemExit for
    the files of a version that keyed ensembles by name (a name twice in the sample gave
    both molecules the later one's conformers): those libraries are not to be reused."""
    failed = json.loads(path.read_text())
    if any(isinstance(f, str) for f in failed):
        raise SystemExit(f"{path.parent}: libraries of an earlier bench_conformers.py "
                         "(molecules keyed by name): remove its sub*.surf and "
                         "*not_embedded.json files and run again")
    return failed


def ensembles(chosen: list, k: int, threads: int, relax: bool = True) -> tuple:
    """Per molecule (by molecule_key) its first record's k ETKDG conformers, unrelaxed
    and relaxed (the same embedding; relax=False: unrelaxed only), and which force field
    relaxed it; molecules that do not embed are left out of every arm (failed: [file,
    index, name] each)."""
    raw, relaxed, fields, failed = {}, {}, {}, []
    t = {"raw": 0.0, "relaxed": 0.0}
    for _, g in chosen:
        first, key = g.molecules[0], molecule_key(g)
        t0 = time.perf_counter()
        conformers = generated_or_left_out(first, k, threads=threads, minimize=False)
        t1 = time.perf_counter()
        if conformers is None:
            failed.append([*key, g.name])
            continue
        raw[key] = conformers
        if relax:
            relaxed[key] = generate_conformers(first, k, threads=threads, minimize=True)
        t["raw"] += t1 - t0
        t["relaxed"] += time.perf_counter() - t1
        if not relax:
            continue
        w = relaxed[key][0].warnings
        fields[key] = "UFF" if any("UFF" in x for x in w) else \
            "none" if any("not relaxed" in x for x in w) else "MMFF"
    return raw, relaxed, fields, failed, t


def with_charges(molecules: list, charges) -> list:
    """The conformers with the record's file charges (when the atoms are the same)."""
    out = []
    for m in molecules:
        m.charges = None if charges is None or len(charges) != len(m.elements) else \
            np.asarray(charges, dtype=np.float64)
        out.append(m)
    return out


def mmff94(molecule):
    """A conformer relaxed with plain MMFF94, its Coulomb term included."""
    from rdkit import Chem
    from surfalign.chem import Molecule, minimize_conformers
    mol = Chem.Mol(molecule.mol)
    minimize_conformers(mol, variant="MMFF94", coulomb=True)
    out = Molecule.from_rdkit(mol, molecule.name, add_hs=False)
    out.source, out.index = molecule.source, molecule.index
    return out


def arm_molecules(arm: str, g: ConformerGroup, raw: dict, relaxed: dict, k: int) -> list:
    first, key = g.molecules[0], molecule_key(g)
    if arm == "dude":
        return [copy.copy(first)]
    if arm == "dude_gasteiger":
        return with_charges([copy.copy(first)], None)
    if arm == "etkdg_mmff94":
        return [mmff94(m) for m in raw[key][:k]]
    base = relaxed if "mmff" in arm else raw
    confs = [copy.copy(m) for m in base[key][:k]]
    return with_charges(confs, first.charges if arm.endswith("_file") else None)


def build(path: Path, arm: str, chosen: list, raw: dict, relaxed: dict, k: int,
          threads: int) -> Path:
    """The arm's library (prepare_groups, as `surfalign prepare` runs it), made once, of
    the molecules `raw` holds (by molecule_key)."""
    if path.exists():
        return path
    opts = library_options()
    fingerprint = options_fingerprint(opts)
    tmp = path.with_suffix(".tmp.surf")
    if tmp.exists():
        tmp.unlink()
    groups = []
    for _, g in chosen:
        if molecule_key(g) not in raw:
            continue
        # (source, index) names a molecule in a screen: the arm and the DUD-E file
        source = f"{arm}:{Path(g.source).name}"
        molecules = arm_molecules(arm, g, raw, relaxed, k)
        for m in molecules:
            m.source = source
        groups.append(ConformerGroup(name=g.name, source=source, index=g.index,
                                     molecules=molecules))
    with LibraryWriter(str(tmp), fingerprint, opts, 0) as writer:
        for start in range(0, len(groups), 64):
            rows, errors = prepare_groups(groups[start:start + 64], 0, threads, opts)
            for e in errors:
                say(f"{arm}: {e}")
            writer.append(rows, errors)
    tmp.rename(path)
    return path


def sample_arguments(p: argparse.ArgumentParser) -> None:
    """--work, --decoys and --seed: where the libraries go and the sample they are of,
    the same for every experiment on these conformers (bench_ensemble.py too)."""
    p.add_argument("--work", default=str(REPO / "build" / "bench_conformers"))
    p.add_argument("--decoys", type=int, default=600, help="decoy molecules sampled")
    p.add_argument("--seed", type=int, default=20261218)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sample_arguments(p)
    p.add_argument("--k", default="1,3", help="conformers per molecule, comma list")
    p.add_argument("--arms", default=",".join(ARMS), help="comma list of " + ", ".join(ARMS))
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--json", metavar="FILE")
    args = p.parse_args(argv)
    if not DUDE.exists():
        raise SystemExit(f"needs {DUDE} (../shared/data/dude_fabp4)")
    ks = sorted({int(x) for x in args.k.split(",")})
    arms = [a for a in args.arms.split(",") if a]
    for a in arms:
        if a not in ARMS:
            raise SystemExit(f"unknown arm {a}: one of {', '.join(ARMS)}")
    work = Path(args.work)
    work.mkdir(parents=True, exist_ok=True)
    chosen = sample(args.decoys, args.seed)
    n_act = sum(1 for a, _ in chosen if a)
    say(f"{n_act} actives, {len(chosen) - n_act} decoys (seed {args.seed}); "
        f"ETKDG ensembles of {ks[-1]}")

    def path_of(arm, k):
        tag = arm if arm.startswith("dude") else f"{arm}_k{k}"
        return tag, work / f"sub{args.decoys}_{args.seed}_{tag}.surf"

    # the ensembles are generated only when a library is still to be built
    left_out = work / f"sub{args.decoys}_{args.seed}_not_embedded.json"
    if left_out.exists() and all(path_of(a, k)[1].exists() for k in ks for a in arms):
        raw = relaxed = fields = {}
        failed, t_gen = read_left_out(left_out), {}
        say("every library of this run exists: reused (the ensembles not generated again)")
    else:
        raw, relaxed, fields, failed, t_gen = ensembles(chosen, ks[-1], args.threads)
        left_out.write_text(json.dumps(failed))
    per_arm = {}                # tag -> {tool: {name: score}}: the paired comparisons
    base_of = {}                # tag -> the tag of the unrelaxed ETKDG arm of its K
    counts = {f: sum(1 for v in fields.values() if v == f) for f in ("MMFF", "UFF", "none")}
    if t_gen:
        say(f"relaxed with MMFF94(s) {counts['MMFF']}, UFF {counts['UFF']} (no MMFF94 "
            f"parameters), not relaxed {counts['none']}; not embedded {len(failed)}; "
            f"generation {t_gen['raw']:.0f} s unrelaxed, {t_gen['relaxed']:.0f} s relaxed")
    active = {molecule_key(g) for a, g in chosen if a}
    record = {"script": "scripts/bench_conformers.py", "machine": machine(),
              "versions": versions(), "date": time.strftime("%Y-%m-%d"),
              # where the files went is no part of how the figures were made
              "args": {**vars(args), "work": None, "json": None},
              "sample": {"actives": n_act, "decoys": len(chosen) - n_act, "seed": args.seed,
                         "not_embedded": failed},
              # None when the libraries were reused (not generated in this run)
              "force_field": counts if t_gen else None,
              "generation_seconds": t_gen or None, "runs": {}}
    # what every arm's screen must score: the sample less the molecules not embedded
    expected = (n_act - len(left_out_keys(failed) & active), len(chosen) - len(failed))
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
    for k in ks:
        for arm in arms:
            if arm.startswith("dude") and k != ks[0]:
                continue            # one conformer, the record's: the same for every K
            tag, path = path_of(arm, k)
            base_of[tag] = path_of("etkdg", k)[0]
            lib = build(path, arm, chosen, raw, relaxed, k, args.threads)
            per_arm[tag] = {}
            record["runs"][tag] = enrichment_run(tag, lib, lambda h: hit_key(h) in active,
                                                 args.threads, scores_out=per_arm[tag])
            got = record["runs"][tag]["n_actives"], record["runs"][tag]["n_molecules"]
            if got != expected:
                raise SystemExit(f"{tag}: scored {got[1]} molecules ({got[0]} actives) of "
                                 f"{expected[1]}: molecules mixed up")
            if args.json:
                write_json(args.json, record)       # after every run: a partial record
    say("\n== summary: ROC AUC / EF1 % / BEDROC20; surfalign - shape+colour AUC (95 %)")
    for tag, r in record["runs"].items():
        s = r["scores"]
        d = r["auc_difference_95"]["rdShapeAlign shape+colour"]
        say(f"{tag:22} " + "  ".join(
            f"{name.split()[-1]} {s[name]['auc']:.3f}/{s[name]['ef1']:.1f}/"
            f"{s[name]['bedroc20']:.3f}" for name in
            ("surfalign similarity", "rdShapeAlign shape", "rdShapeAlign shape+colour")) +
            f"  diff {d['difference']:+.3f} ({d['low']:+.3f}..{d['high']:+.3f})")
    # each tool against itself on the unrelaxed ETKDG conformers, paired by molecule:
    # whether an arm's change is more than the sample of actives moves an AUC
    say("\n== each arm less etkdg of the same K, per tool: ROC AUC difference (paired "
        "bootstrap 95 %)")
    record["paired_vs_etkdg"] = {}
    for tag, scores in per_arm.items():
        base = base_of[tag]
        if tag == base or base not in per_arm:
            continue
        names = [n for n in scores["active"] if n in per_arm[base]["active"]]
        labels = [scores["active"][n] for n in names]
        line, out = [], {}
        for tool in ("surfalign similarity", "rdShapeAlign shape",
                     "rdShapeAlign shape+colour"):
            d, low, high = auc_difference([scores[tool][n] for n in names],
                                          [per_arm[base][tool][n] for n in names], labels)
            # how the arm moves each molecule's score, actives and decoys apart
            change = np.array([scores[tool][n] - per_arm[base][tool][n] for n in names])
            is_active = np.array(labels, dtype=bool)
            out[tool] = {"difference": d, "low": low, "high": high,
                         "median_change_actives": float(np.median(change[is_active])),
                         "median_change_decoys": float(np.median(change[~is_active]))}
            line.append(f"{tool.split()[-1]} {d:+.3f} ({low:+.3f}..{high:+.3f}; median "
                        f"score change a {out[tool]['median_change_actives']:+.3f} "
                        f"d {out[tool]['median_change_decoys']:+.3f})")
        record["paired_vs_etkdg"][f"{tag} - {base}"] = out
        say(f"{tag + ' - ' + base:34} " + "\n    ".join(line))
    if args.json:
        write_json(args.json, record)
        say(f"\nwritten: {args.json}")


if __name__ == "__main__":
    main()
