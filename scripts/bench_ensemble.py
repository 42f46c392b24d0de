"""Why K generated conformers lower surfalign's DUD-E fabp4 enrichment (issue 12): every
conformer's score terms, and what the maximum over a molecule's conformers does to
each of them, actives against decoys.

Sample: every active (47 molecules) and bench_conformers.py's seeded sample of
--decoys decoy molecules, each molecule's first record; its --k seeded ETKDG conformers
(surfalign.conformers.generate_conformers, unrelaxed, RMSD-pruned, as `surfalign
prepare --conformers K` makes them), prepared once into a library in --work as
bench_conformers.py builds its arms. Every conformer is aligned onto the crystal
ligand as `surfalign.screen` aligns it (the Screen's own query and matching options,
top 1) and its pose's terms are kept: the final score (similarity, tversky), its
surface, volume and colour terms, the paper's score, coverages, and the raw areas and
Gaussian overlaps behind the Tanimoto forms (A_P, A_R, the shared area I; O_PP, O_RR,
O_PR), with rdShapeAlign's shape and shape + colour scores of the same conformer, its
heavy-atom radius of gyration and the molecule's rotatable bonds and heavy atoms. The
molecule ranking by the best final score is checked against `surfalign.screen` of the
same library (the same numbers, or the script stops).

Then the tables: (1) ROC AUC / EF1 % / BEDROC20 of each term at K = 1 (the first
conformer) and at K (the best conformer by that term, and the term's value at the
conformer the final score picks); (2) how much the best score rises from K = 1 to K,
actives against decoys, the AUC with the rises dealt out at random among the
molecules (what the rise does as pure noise), and the rise's Spearman correlation
with rotatable bonds, heavy atoms and the spread of the SES area and radius of
gyration over the conformers; (3) whether the conformer the final score picks is the
one closest in shape to the query (rdShapeAlign's shape Tanimoto, surfalign's volume
term), and how its area and radius of gyration sit within its ensemble; then the
first conformer aligned in --copies frames (random rigid motions: the alignment's own
scatter, no conformation); (4) a molecule's score recomputed from the stored raw terms
(no engine change): other ways to take it from the conformers, for surfalign and
rdShapeAlign alike, and the molecule's size in place of each conformer's in the
Tanimoto forms, each against the same tool's best conformer, paired bootstrap 95 %;
(5) DUD-E's own record of each molecule (bench_conformers.py's "dude" arm) against
its ETKDG conformers, term by term; (6) each term's AUC within the molecules smaller
than the query and within the rest. Libraries and the per-conformer tables
(*_terms.json) are kept in --work and reused.

    python scripts/bench_ensemble.py --decoys 600 --k 10 --json bench_out/ensemble.json
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_common import (auc_difference, machine, random_motion, roc_auc,  # noqa: E402
                          versions)
from bench_conformers import (build, ensembles, left_out_keys, molecule_key,  # noqa: E402
                              read_left_out, sample, sample_arguments)
from bench_screen import (CRYSTAL, DUDE, figures, library_molecules, rdshape_score,  # noqa: E402
                          say)

import surfalign  # noqa: E402
from surfalign import _engine  # noqa: E402
from surfalign.files import write_json  # noqa: E402
from surfalign.library import Library  # noqa: E402
from surfalign.screen import Screen  # noqa: E402

# the per-conformer fields of an alignment kept as the engine returns them
ALIGN_FIELDS = ("similarity", "tversky", "score", "surface_similarity", "surface_tversky",
                "volume_similarity", "volume_tversky", "colour_similarity",
                "colour_tversky", "probe_coverage", "reference_coverage", "rmsd",
                "n_matched")


def library_path(work: Path, n_decoys: int, seed: int, k: int) -> Path:
    # bench_conformers.py's name for its unrelaxed ETKDG arm of this sample and K
    return work / f"sub{n_decoys}_{seed}_etkdg_k{k}.surf"


def make_library(work: Path, chosen: list, n_decoys: int, seed: int, k: int,
                 threads: int) -> tuple:
    """The sample's K-conformer library (built once) and the molecules not embedded."""
    path = library_path(work, n_decoys, seed, k)
    left_out = work / f"sub{n_decoys}_{seed}_k{k}_not_embedded.json"
    if path.exists() and left_out.exists():
        return path, read_left_out(left_out)
    t0 = time.perf_counter()
    raw, _, _, failed, _ = ensembles(chosen, k, threads, relax=False)
    left_out.write_text(json.dumps(failed))
    build(path, "etkdg", chosen, raw, {}, k, threads)
    say(f"library {path.name}: {sum(len(v) for v in raw.values())} conformers of "
        f"{len(raw)} molecules in {time.perf_counter() - t0:.0f} s")
    return path, failed


def heavy_rg(mol) -> float:
    """Radius of gyration of the heavy atoms (unweighted), Å."""
    xyz = mol.GetConformer().GetPositions()
    heavy = [a.GetIdx() for a in mol.GetAtoms() if a.GetAtomicNum() > 1]
    x = xyz[heavy]
    return float(np.sqrt(((x - x.mean(axis=0)) ** 2).sum(axis=1).mean()))


def conformer_terms(library: Path, active: set, threads: int) -> tuple:
    """(one dict per conformer, the query's areas and volumes): every conformer of the
    library aligned onto the crystal ligand with the Screen's own query and options."""
    from rdkit import Chem
    from rdkit.Chem import rdMolDescriptors
    run = Screen(str(CRYSTAL), str(library), top=0, threads=threads)
    query = run.query[0].descriptor()
    options = run.settings.matching
    aligner = _engine.Aligner(query, **options)
    with Library(str(library)) as lib:
        rows = lib.rows()
    surfaces = [r.surface().descriptor for r in rows]

    def one(surface):
        result = aligner.align(surface)
        if not result:
            return None, None, None
        r = result[0]
        area = _engine.surface_overlap(query, surface, r["transform"], **options)
        volume = _engine.volume_overlap(query, surface, r["transform"], **options)
        return r, area, volume

    t0 = time.perf_counter()
    with ThreadPoolExecutor(max_workers=max(1, threads)) as pool:
        outcomes = list(pool.map(one, surfaces))
    say(f"aligned {len(rows)} conformers in {time.perf_counter() - t0:.0f} s")
    crystal = Chem.MolFromMol2File(str(CRYSTAL), removeHs=False)
    mols = library_molecules(library)
    t0 = time.perf_counter()
    out, q = [], None
    for row, (r, area, volume) in zip(rows, outcomes):
        mol = mols[(row.source, row.molecule)][row.conformer]
        # a molecule is its name and first record (a name can come back later in a file)
        rec = {"key": f"{row.name}#{row.index}", "name": row.name, "source": row.source,
               "molecule": row.molecule, "active": row.name in active,
               "conformer": row.conformer,
               "heavy_atoms": mol.GetNumHeavyAtoms(),
               "rotatable_bonds": rdMolDescriptors.CalcNumRotatableBonds(mol),
               "rg": heavy_rg(mol), "n_points": row.n_points,
               "rdshape_shape": rdshape_score(crystal, mol, False),
               "rdshape_colour": rdshape_score(crystal, mol, True)}
        if r is None:
            rec.update({f: 0.0 for f in ALIGN_FIELDS})
        else:
            rec.update({f: float(r[f]) for f in ALIGN_FIELDS})
            rec.update({"probe_area": area["probe_area"], "shared_area": area["shared_area"],
                        "probe_volume": volume["probe_volume"],
                        "volume_overlap": volume["volume_overlap"],
                        "probe_colour": volume["probe_colour"],
                        "colour_overlap": volume["colour_overlap"]})
            q = q or {"reference_area": area["reference_area"],
                      "reference_volume": volume["reference_volume"],
                      "reference_colour": volume["reference_colour"]}
        out.append(rec)
    say(f"rdShapeAlign (shape, shape + colour) of {len(rows)} conformers in "
        f"{time.perf_counter() - t0:.0f} s")
    q["rg"] = heavy_rg(crystal)
    q["heavy_atoms"] = crystal.GetNumHeavyAtoms()
    return out, q


DESCRIPTOR_ARRAYS = ("points", "normals", "point_class", "potential", "lipophilicity",
                     "shape_index", "atom_xyz", "atom_type", "ses_atoms", "ses_radii",
                     "point_area")


def moved_descriptor(descriptor, rotation: np.ndarray, shift: np.ndarray) -> dict:
    """The descriptor (as the engine's dict) of the same conformer turned about its
    points' centroid and moved: the same geometry in another frame."""
    d = {k: np.asarray(getattr(descriptor, k)) for k in DESCRIPTOR_ARRAYS}
    d = {k: v for k, v in d.items() if len(v)}
    centre = d["points"].mean(axis=0)
    for k in ("points", "atom_xyz", "ses_atoms"):
        if k in d:
            d[k] = np.ascontiguousarray((d[k] - centre) @ rotation.T + centre + shift)
    d["normals"] = np.ascontiguousarray(d["normals"] @ rotation.T)
    d["probe_radius"] = descriptor.probe_radius
    return d


def copies_terms(library: Path, copies: int, seed: int, threads: int) -> dict:
    """{molecule key: [similarity of each copy]}: each molecule's first conformer aligned in
    `copies` frames (the first its own, the others random rigid motions,
    bench_common.random_motion): the same geometry each time, so what the maximum over
    them gains is the alignment's own scatter, no conformation."""
    run = Screen(str(CRYSTAL), str(library), top=0, threads=threads)
    aligner = _engine.Aligner(run.query[0].descriptor(), **run.settings.matching)
    rng = np.random.default_rng(seed)
    with Library(str(library)) as lib:
        rows = [r for r in lib.rows() if r.conformer == 0]
    jobs = []
    for r in rows:
        d = r.surface().descriptor
        key = f"{r.name}#{r.index}"         # as conformer_terms keys a molecule
        jobs.append((key, d))
        for _ in range(copies - 1):
            jobs.append((key, moved_descriptor(d, *random_motion(rng))))

    def one(job):
        result = aligner.align(job[1])
        return float(result[0]["similarity"]) if result else 0.0

    with ThreadPoolExecutor(max_workers=max(1, threads)) as pool:
        values = list(pool.map(one, jobs))
    out = {}
    for (name, _), v in zip(jobs, values):
        out.setdefault(name, []).append(v)
    return out


def terms_of(library: Path, active: set, threads: int) -> dict:
    """conformer_terms of a library, checked against the screen, kept beside it."""
    table = library.with_name(f"{library.stem}_terms.json")
    if table.exists():
        return json.loads(table.read_text())
    conformers, query = conformer_terms(library, active, threads)
    check_against_screen(library, conformers, threads)
    data = {"conformers": conformers, "query": query}
    table.write_text(json.dumps(data))
    return data


def check_against_screen(library: Path, conformers: list, threads: int) -> None:
    """Each molecule's best similarity here must be the screen's: the same alignment."""
    result = surfalign.screen(str(CRYSTAL), str(library), top=0, threads=threads)
    best = {}                   # a screen names a molecule by its source and index
    for c in conformers:
        key = (c["source"], c["molecule"])
        best[key] = max(best.get(key, 0.0), c["similarity"])
    bad = [h.name for h in result.hits
           if abs(best.get((h.source, h.index), -1) - h.similarity) > 1e-9]
    if bad or len(best) != len(result.hits):
        raise SystemExit(f"the per-conformer alignments differ from surfalign.screen's for "
                         f"{len(bad)} molecules (e.g. {bad[:3]})")
    say(f"checked: each of {len(best)} molecules' best similarity is surfalign.screen's")


# ------------------------------------------------------------------------- analysis

# the terms tabled, as the engine names them, and rdShapeAlign's on the same conformers
TERMS = ("similarity", "tversky", "score", "surface_similarity", "volume_similarity",
         "colour_similarity", "surface_tversky", "volume_tversky", "colour_tversky",
         "probe_coverage", "reference_coverage", "rdshape_shape", "rdshape_colour")


def by_molecule(conformers: list) -> dict:
    """{molecule key: {field: array over its conformers, in conformer order}}."""
    out = {}
    for c in sorted(conformers, key=lambda c: (c["key"], c["conformer"])):
        m = out.setdefault(c["key"], {})
        for key, value in c.items():
            m.setdefault(key, []).append(value)
    return {name: {k: np.asarray(v) if k not in ("name", "key", "source") else v[0]
                   for k, v in m.items()} for name, m in out.items()}


def ranks(x) -> np.ndarray:
    """Ranks from 1 (ties: their mean rank), for a rank correlation."""
    x = np.asarray(x, dtype=float)
    order = np.argsort(x, kind="stable")
    r = np.empty(len(x))
    r[order] = np.arange(1, len(x) + 1)
    for v in np.unique(x):
        tie = x == v
        if tie.sum() > 1:
            r[tie] = r[tie].mean()
    return r


def spearman(a, b) -> float:
    return float(np.corrcoef(ranks(a), ranks(b))[0, 1])


def scored(values: dict, active: dict) -> dict:
    """ROC AUC, EF1 % and BEDROC20 of a ranking of the molecules by values (the
    figures of bench_screen's runs)."""
    return figures(sorted(values), values, active)


def fmt(f: dict) -> str:
    return f"{f['auc']:.3f} / {f['ef1']:4.1f} / {f['bedroc20']:.3f}"


def term_table(mols: dict, active: dict) -> dict:
    """(1) Each term at K = 1, its own best over the conformers, and its value at the
    conformer the final score picks."""
    say("\n== (1) per term: ROC AUC / EF1 % / BEDROC20; K = 1 the first conformer, "
        "K the best by the term itself, and at the final score's best conformer")
    say(f"{'term':20} {'K = 1':>22} {'best of K by itself':>22} {'at the best by similarity':>26}")
    out = {}
    for t in TERMS:
        first = {n: float(m[t][0]) for n, m in mols.items()}
        best = {n: float(m[t].max()) for n, m in mols.items()}
        pick = {n: float(m[t][int(np.argmax(m["similarity"]))]) for n, m in mols.items()}
        out[t] = {"k1": scored(first, active), "best": scored(best, active),
                  "at_similarity_best": scored(pick, active)}
        say(f"{t:20} {fmt(out[t]['k1']):>22} {fmt(out[t]['best']):>22} "
            f"{fmt(out[t]['at_similarity_best']):>26}")
    return out


def rise_table(mols: dict, active: dict) -> dict:
    """(2) How the best score rises from K = 1 to K, actives against decoys, and with
    what it grows."""
    names = sorted(mols)
    act = np.array([active[n] for n in names], dtype=bool)
    say("\n== (2) rise of each molecule's best from K = 1 to K: median (actives | "
        "decoys), share that rose; AUC with only the actives' (only the decoys') scores "
        "at K, and with each molecule's rise given to a random other (mean of 200)")
    out = {}
    for t in ("similarity", "surface_similarity", "volume_similarity", "colour_similarity",
              "rdshape_shape", "rdshape_colour"):
        first = np.array([mols[n][t][0] for n in names])
        best = np.array([mols[n][t].max() for n in names])
        rise = best - first
        only_act = np.where(act, best, first)
        only_dec = np.where(act, first, best)
        # the rise dealt out at random among the molecules: what it does as pure noise
        rng = np.random.default_rng(0)
        shuffled = float(np.mean([roc_auc(first + rng.permutation(rise), act)
                                  for _ in range(200)]))
        out[t] = {"auc_rise_shuffled": shuffled,
                  "sd_rise": float(rise.std()), "sd_k1": float(first.std()),
                  "separation_k1": float(first[act].mean() - first[~act].mean()),
                  "median_rise_actives": float(np.median(rise[act])),
                  "median_rise_decoys": float(np.median(rise[~act])),
                  "rose_actives": float((rise[act] > 1e-9).mean()),
                  "rose_decoys": float((rise[~act] > 1e-9).mean()),
                  "auc_k1": roc_auc(first, act), "auc_k": roc_auc(best, act),
                  "auc_actives_at_k_only": roc_auc(only_act, act),
                  "auc_decoys_at_k_only": roc_auc(only_dec, act)}
        o = out[t]
        say(f"{t:20} rise {o['median_rise_actives']:+.3f} | {o['median_rise_decoys']:+.3f}"
            f", rose {o['rose_actives']:.0%} | {o['rose_decoys']:.0%}; AUC {o['auc_k1']:.3f}"
            f" -> {o['auc_k']:.3f} (actives at K only {o['auc_actives_at_k_only']:.3f}, "
            f"decoys at K only {o['auc_decoys_at_k_only']:.3f}; the rises shuffled "
            f"{o['auc_rise_shuffled']:.3f}); SD of the rise {o['sd_rise']:.3f}, of K = 1 "
            f"{o['sd_k1']:.3f}, K = 1 mean actives less decoys {o['separation_k1']:+.3f}")
    # what the rise of the final score grows with
    rise = np.array([mols[n]["similarity"].max() - mols[n]["similarity"][0] for n in names])
    props = {
        "conformers": np.array([len(mols[n]["similarity"]) for n in names]),
        "rotatable_bonds": np.array([mols[n]["rotatable_bonds"][0] for n in names]),
        "heavy_atoms": np.array([mols[n]["heavy_atoms"][0] for n in names]),
        "area_spread": np.array([np.ptp(mols[n]["probe_area"]) / np.median(mols[n]["probe_area"])
                                 for n in names]),
        "rg_spread": np.array([np.ptp(mols[n]["rg"]) for n in names]),
        "similarity_sd": np.array([mols[n]["similarity"].std() for n in names]),
    }
    say("Spearman correlation of the final score's rise with (all | actives | decoys); "
        "the property's median (actives | decoys)")
    out["correlation"] = {}
    for key, v in props.items():
        c = (spearman(rise, v), spearman(rise[act], v[act]), spearman(rise[~act], v[~act]))
        out["correlation"][key] = {"all": c[0], "actives": c[1], "decoys": c[2],
                                   "median_actives": float(np.median(v[act])),
                                   "median_decoys": float(np.median(v[~act]))}
        say(f"  {key:18} {c[0]:+.2f} | {c[1]:+.2f} | {c[2]:+.2f};  median "
            f"{np.median(v[act]):.3g} | {np.median(v[~act]):.3g}")
    return out


def pick_table(mols: dict, active: dict, query: dict) -> dict:
    """(3) The conformer the final score picks: the one closest in shape to the query?
    Where its area and radius of gyration sit within the molecule's ensemble."""
    names = [n for n in sorted(mols) if len(mols[n]["similarity"]) > 1]
    act = np.array([active[n] for n in names], dtype=bool)
    say(f"\n== (3) the best conformer by the final score, molecules with more than one "
        f"conformer ({act.sum()} actives | {(~act).sum()} decoys): actives | decoys")
    rows = {}

    def row(label, values, fmt_="{:.2f}"):
        v = np.asarray(values, dtype=float)
        rows[label] = {"actives": float(np.mean(v[act])), "decoys": float(np.mean(v[~act]))}
        say(f"  {label:62} {fmt_.format(rows[label]['actives'])} | "
            f"{fmt_.format(rows[label]['decoys'])}")

    pick = [int(np.argmax(mols[n]["similarity"])) for n in names]

    def same(term):
        return [p == int(np.argmax(mols[n][term])) for n, p in zip(names, pick)]

    row("picks the conformer rdShapeAlign shape rates best (share)", same("rdshape_shape"))
    row("picks the conformer surfalign's volume term rates best", same("volume_similarity"))
    row("picks the conformer the surface term rates best", same("surface_similarity"))
    row("picks the first conformer", [p == 0 for p in pick])

    def rank_within(values, p):
        # 0: the smallest of the ensemble, 1: the largest
        return float((values < values[p]).sum() + 0.5 * ((values == values[p]).sum() - 1)) / \
            (len(values) - 1)

    row("its SES area's rank in its ensemble (0 smallest, 1 largest)",
        [rank_within(mols[n]["probe_area"], p) for n, p in zip(names, pick)])
    row("its radius of gyration's rank in its ensemble",
        [rank_within(mols[n]["rg"], p) for n, p in zip(names, pick)])
    row("its SES area / the ensemble's median",
        [mols[n]["probe_area"][p] / np.median(mols[n]["probe_area"]) for n, p in zip(names, pick)],
        "{:.3f}")
    row("the ensemble's median SES area / the query's A_R",
        [np.median(mols[n]["probe_area"]) / query["reference_area"] for n in names], "{:.3f}")
    row("surface term at the pick less at the median-area conformer",
        [mols[n]["surface_similarity"][p] - np.median(mols[n]["surface_similarity"])
         for n, p in zip(names, pick)], "{:+.3f}")
    return rows


def tanimoto(overlap, own, other):
    return np.clip(overlap / np.maximum(own + other - overlap, 1e-12), 0.0, 1.0)


def recombined(m: dict, query: dict, weights: dict, size=None) -> np.ndarray:
    """The final score of each conformer from its raw terms (alignment.hpp's Tanimoto
    forms); size(values) replaces each conformer's own area and self-overlaps by one
    figure of the molecule's (e.g. np.median: a size no conformation changes)."""
    own = (lambda v: v) if size is None else (lambda v: np.full_like(v, size(v)))
    shared = np.minimum(m["shared_area"], query["reference_area"])
    terms = {"surface": tanimoto(shared, own(m["probe_area"]), query["reference_area"]),
             "volume": tanimoto(m["volume_overlap"], own(m["probe_volume"]),
                                query["reference_volume"]),
             "colour": tanimoto(m["colour_overlap"], own(m["probe_colour"]),
                                query["reference_colour"])}
    w = sum(weights.values())
    return sum(weights[k] * terms[k] for k in terms) / w


def top_mean(values: np.ndarray, n: int) -> float:
    return float(np.sort(values)[::-1][:n].mean())


# how a molecule's score is taken from its conformers' (values in conformer order)
AGGREGATES = {
    "best conformer (the default)": lambda v: v.max(),
    "first conformer (K = 1)": lambda v: v[0],
    "mean of the best 2": lambda v: top_mean(v, 2),
    "mean of the best 3": lambda v: top_mean(v, 3),
    "median": lambda v: np.median(v),
    "mean": lambda v: v.mean(),
}


def variant_table(mols: dict, active: dict, query: dict, copies: dict) -> dict:
    """(4) Scores of a molecule recomputed from the stored terms, each against the
    default (its best conformer's) on the same molecules: how the conformers are
    aggregated, for surfalign and for rdShapeAlign; the molecule's size in place of
    each conformer's in the Tanimoto forms; the final score's parts alone."""
    defaults = surfalign.align_defaults()
    weights = {k: defaults[f"{k}_score_weight"] for k in ("surface", "volume", "colour")}
    names = sorted(mols)
    # the recombination must give the engine's similarity back
    err = max(float(np.abs(recombined(mols[n], query, weights) - mols[n]["similarity"]).max())
              for n in names)
    if err > 1e-6:
        raise SystemExit(f"the terms recombined differ from the engine's similarity by {err}")
    per_conformer = {
        "the molecule's median A_P in the surface Tanimoto": lambda m: recombined(
            {**m, "probe_area": np.full_like(m["probe_area"], np.median(m["probe_area"]))},
            query, weights),
        "its median A_P and self-overlaps in all three": lambda m: recombined(
            m, query, weights, np.median),
        "its largest A_P and self-overlaps in all three": lambda m: recombined(
            m, query, weights, np.max),
        "surface term alone": lambda m: m["surface_similarity"],
        "volume and colour terms alone": lambda m: (
            weights["volume"] * m["volume_similarity"] + weights["colour"] *
            m["colour_similarity"]) / (weights["volume"] + weights["colour"]),
    }
    say("\n== (4) a molecule's score recomputed from the stored terms: ROC AUC / EF1 % / "
        "BEDROC20, and its AUC less that of the same tool's best conformer (paired "
        "bootstrap 95 %)")
    labels = [active[n] for n in names]
    out = {}

    def line(tool, label, values, base):
        fig = scored(dict(zip(names, values)), active)
        d, low, high = auc_difference(values, base, labels)
        out.setdefault(tool, {})[label] = {**fig, "auc_difference": d, "low": low,
                                           "high": high}
        say(f"  {label:66} {fmt(fig)}   {d:+.3f} ({low:+.3f} to {high:+.3f})")

    for tool in ("similarity", "rdshape_shape", "rdshape_colour"):
        say(f" {tool}")
        base = [float(mols[n][tool].max()) for n in names]
        for label, f in AGGREGATES.items():
            line(tool, label, [float(f(mols[n][tool])) for n in names], base)
        if tool != "similarity":
            continue
        if copies:
            line(tool, "first conformer, best of its frames", [max(copies[n]) for n in names],
                 base)
        for label, f in per_conformer.items():
            line(tool, f"{label}, best conformer",
                 [float(f(mols[n]).max()) for n in names], base)
    return out


def record_table(records: dict, mols: dict, active: dict) -> dict:
    """(5) DUD-E's own record of each molecule against its ETKDG conformers: each term's
    AUC, and how much replacing the record by the first ETKDG conformer moves each term,
    actives against decoys; where the record's SES area and radius of gyration sit
    within the ETKDG ensemble."""
    names = sorted(set(records) & set(mols))
    act = np.array([active[n] for n in names], dtype=bool)
    say(f"\n== (5) DUD-E's record against the ETKDG conformers ({len(names)} molecules): "
        f"ROC AUC record | first ETKDG conformer | best of K; median change record -> "
        f"first conformer (actives | decoys)")
    out = {}
    for t in ("similarity", "surface_similarity", "volume_similarity", "colour_similarity",
              "rdshape_shape", "rdshape_colour"):
        rec = np.array([records[n][t][0] for n in names])
        first = np.array([mols[n][t][0] for n in names])
        best = np.array([mols[n][t].max() for n in names])
        change = first - rec
        out[t] = {"auc_record": roc_auc(rec, act), "auc_first": roc_auc(first, act),
                  "auc_best": roc_auc(best, act),
                  "median_change_actives": float(np.median(change[act])),
                  "median_change_decoys": float(np.median(change[~act]))}
        o = out[t]
        say(f"  {t:20} {o['auc_record']:.3f} | {o['auc_first']:.3f} | {o['auc_best']:.3f};"
            f"  {o['median_change_actives']:+.3f} | {o['median_change_decoys']:+.3f}")

    def within(field):
        # the record's value's rank among the molecule's ETKDG conformers, 0 to 1
        return np.array([float((mols[n][field] < records[n][field][0]).mean())
                         for n in names])

    for field in ("probe_area", "rg"):
        w = within(field)
        ratio = np.array([records[n][field][0] / np.median(mols[n][field]) for n in names])
        out[field] = {"rank_actives": float(np.mean(w[act])),
                      "rank_decoys": float(np.mean(w[~act])),
                      "ratio_actives": float(np.median(ratio[act])),
                      "ratio_decoys": float(np.median(ratio[~act]))}
        o = out[field]
        say(f"  the record's {field} among its ETKDG conformers' (0 below all, 1 above "
            f"all): {o['rank_actives']:.2f} | {o['rank_decoys']:.2f}; over their median "
            f"{o['ratio_actives']:.3f} | {o['ratio_decoys']:.3f}")
    return out


# A molecule is "smaller than the query" at most this fraction of its heavy atoms: a
# Tanimoto form's union is then mostly the query's own part, whatever the pose.
SMALLER = 0.75


def size_table(mols: dict, active: dict, query: dict, records=None) -> dict:
    """(6) Each term's ROC AUC within the molecules smaller than the query (at most
    SMALLER of its heavy atoms) and within the rest: DUD-E property-matches every decoy
    to an active, so within each part actives compete with decoys of their own size. At
    K = 1 (the first conformer), at the best of K by the final score, and on DUD-E's own
    records when given."""
    cut = SMALLER * query["heavy_atoms"]
    parts = {"smaller": lambda m: m["heavy_atoms"][0] <= cut,
             "the rest": lambda m: m["heavy_atoms"][0] > cut}
    say(f"\n== (6) ROC AUC within a size: at most {SMALLER:g} of the query's "
        f"{query['heavy_atoms']} heavy atoms, and above; first conformer | best of K by "
        f"the final score" + (" | DUD-E's record" if records else ""))
    out = {}
    for part, inside in parts.items():
        names = sorted(n for n, m in mols.items() if inside(m))
        if records:
            names = [n for n in names if n in records]
        act = np.array([active[n] for n in names], dtype=bool)
        o = out[part] = {"heavy_atoms_cut": cut, "actives": int(act.sum()),
                         "decoys": int((~act).sum())}
        say(f" {part}: {o['actives']} actives, {o['decoys']} decoys")
        if not act.any() or act.all():
            continue
        for t in ("similarity", "surface_similarity", "volume_similarity",
                  "colour_similarity", "rdshape_shape", "rdshape_colour"):
            first = [float(mols[n][t][0]) for n in names]
            # rdShapeAlign's best conformer by its own score, surfalign's by the final score
            pick = [float(mols[n][t].max()) if t.startswith("rdshape") else
                    float(mols[n][t][int(np.argmax(mols[n]["similarity"]))]) for n in names]
            row = o[t] = {"auc_first": roc_auc(first, act), "auc_best": roc_auc(pick, act)}
            if records:
                row["auc_record"] = roc_auc([float(records[n][t][0]) for n in names], act)
            say(f"  {t:20} {row['auc_first']:.3f} | {row['auc_best']:.3f}"
                + (f" | {row['auc_record']:.3f}" if records else ""))
    return out


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sample_arguments(p)
    p.add_argument("--k", type=int, default=10, help="conformers per molecule")
    p.add_argument("--copies", type=int, default=10,
                   help="frames the first conformer is aligned in (1: none)")
    p.add_argument("--no-records", dest="records", action="store_false",
                   help="leave out the comparison with DUD-E's own records")
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--json", metavar="FILE")
    args = p.parse_args(argv)
    if not DUDE.exists():
        raise SystemExit(f"needs {DUDE} (../shared/data/dude_fabp4)")
    work = Path(args.work)
    work.mkdir(parents=True, exist_ok=True)
    chosen = sample(args.decoys, args.seed)
    active = {g.name for a, g in chosen if a}
    library, failed = make_library(work, chosen, args.decoys, args.seed, args.k,
                                   args.threads)
    data = terms_of(library, active, args.threads)
    say(f"{len(data['conformers'])} conformers; not embedded: {failed}")
    mols = by_molecule(data["conformers"])
    is_active = {n: bool(m["active"][0]) for n, m in mols.items()}
    record = {"script": "scripts/bench_ensemble.py", "machine": machine(),
              "versions": versions(), "date": time.strftime("%Y-%m-%d"),
              "args": {**vars(args), "work": None, "json": None},
              "sample": {"actives": sum(is_active.values()),
                         "decoys": len(mols) - sum(is_active.values()),
                         "conformers": len(data["conformers"]), "not_embedded": failed},
              "query": data["query"]}
    record["terms"] = term_table(mols, is_active)
    record["rise"] = rise_table(mols, is_active)
    record["pick"] = pick_table(mols, is_active, data["query"])
    copies_file = work / f"{library.stem}_copies{args.copies}.json"
    if args.copies > 1 and copies_file.exists():
        copies = json.loads(copies_file.read_text())
    elif args.copies > 1:
        copies = copies_terms(library, args.copies, args.seed, args.threads)
        copies_file.write_text(json.dumps(copies))
    else:
        copies = {}
    if copies:
        names = sorted(mols)
        act = np.array([is_active[n] for n in names], dtype=bool)
        c = np.array([max(copies[n]) - copies[n][0] for n in names])
        scatter = np.array([np.std(copies[n]) for n in names])
        own = np.array([mols[n]["similarity"].std() for n in names])
        record["copies"] = {"copies": args.copies,
                            "median_rise_actives": float(np.median(c[act])),
                            "median_rise_decoys": float(np.median(c[~act])),
                            "median_sd_copies": float(np.median(scatter)),
                            "median_sd_conformers": float(np.median(own))}
        r = record["copies"]
        say(f"\n== the first conformer in {args.copies} frames: best less its own frame's, "
            f"median {r['median_rise_actives']:+.3f} actives | {r['median_rise_decoys']:+.3f}"
            f" decoys; SD of the similarity over the frames {r['median_sd_copies']:.4f} "
            f"(median), over the conformers {r['median_sd_conformers']:.4f}")
    record["variants"] = variant_table(mols, is_active, data["query"], copies)
    if args.records:
        # DUD-E's own record of each molecule, as `surfalign prepare` of the mol2 reads it
        # (bench_conformers.py's "dude" arm), the molecules not embedded left out
        embedded = {molecule_key(g): [] for _, g in chosen
                    if molecule_key(g) not in left_out_keys(failed)}
        dude = build(work / f"sub{args.decoys}_{args.seed}_dude.surf", "dude", chosen,
                     embedded, {}, 1, args.threads)
        records = by_molecule(terms_of(dude, active, args.threads)["conformers"])
        record["records"] = record_table(records, mols, is_active)
    record["sizes"] = size_table(mols, is_active, data["query"],
                                 records if args.records else None)
    if args.json:
        write_json(args.json, record)
        say(f"\nwritten: {args.json}")


if __name__ == "__main__":
    main()
