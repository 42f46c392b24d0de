#!/usr/bin/env python3
"""Pose reproduction and throughput of surfalign against RDKit's aligners, same run.

Peers (all from `pip install rdkit`): rdShapeAlign shape only (useColors=False),
rdShapeAlign with colour (useColors=True, opt_param=0.5: shape and colour weighted
equally in the optimisation), and Open3DAlign (rdMolAlign.GetO3A(...).Align(), MMFF
typing). Every probe is first put in a random rigid pose (fixed seed per pair), so no tool
starts from the answer; success is the heavy-atom, symmetry-aware RMSD of the aligned
probe to its crystal (or modelled) pose (rdMolAlign.CalcRMS, no fitting) within the
set's threshold.

Sets (../shared/data, relative to the repository):
  self     each PKA ligand onto a moved copy of itself (success < 0.5 Å)
  pka      the 13 PKA crystal ligands, all 156 ordered pairs (< 2 Å)
  mac1     SARS-CoV-2 Mac1 fragment hits, pairs in the same site (< 2 Å)
  ev       enterovirus EV-A71 2A and EV-D68 3C fragment hits, same site (< 2 Å)
  fep      pairs within FEP+ congeneric series, modelled poses (< 2 Å)
  bzr      the 10 benzodiazepine-receptor ligands of RDKit's test data, all 90 ordered
           pairs, against their pharmacophore (not crystal) overlay (< 2 Å)
  partial  the largest ring system of each PKA ligand with its first acyclic substituent
           atoms, cut out, in a random pose, onto its parent (< 1 Å to its place there)
  partial_all  the same for every ring system of 6 or more heavy atoms (harder: many
           are a toluene or a phenol, and the parent has two such rings)
  self_ccdc  --ligands CCDC crystal ligands (a seeded sample), each moved by a random
           rigid motion, written to an SDF file and read back (so surfalign samples the
           copy anew), onto the original (< 0.5 Å)
  fragments  --fragments BRICS fragments of CCDC ligands: connected pieces of one to
           three BRICS units of 8 heavy atoms up to 60 % of the parent, cut bonds capped
           with H, a seeded sample (at most 3 per parent), in a random pose, onto the
           parent (< 1 Å to the fragment's place there)
  conformers  the second seeded ETKDG conformer of --ligands CCDC ligands, in a random
           pose, onto the first; success: the RMSD to the first conformer exceeds the
           best rigid superposition's (rdMolAlign.GetBestRMS) by < 0.5 Å
  dude     DUD-E FABP4: the crystal ligand against all actives (the first record of
           each) and a seeded sample of --decoys decoys, their given conformers, the same
           for every tool: ROC AUC and EF1 % of surfalign's final score (similarity,
           rank 1) and of its terms, of the paper's score and of rdShapeAlign shape
           and colour
  fragment_screen  the fragments set as a fragment library: each parent in turn the
           query, all --fragments fragments (random poses) ranked against it; ROC AUC of
           the parent's own fragments among them, surfalign ranked by similarity and, with
           rank_by_tversky, by tversky, rdShapeAlign by shape and (shape + colour) / 2
For every pose set, surfalign's rank 1 is shown next to the best of its top 5 (the gap
its ranking leaves); --poses FILE writes every one of those poses with its RMSD and
every term of its final score (JSON lines), to see what separates a right pose from
the chosen one. Each miss is also told apart: the true pose (the crystal pose, or a
conformer's RMSD-optimal overlay) scored where it lies (surfalign.score) above rank 1
is the search's miss, below it the ranking's (the final score prefers the pose found).
Same site: centroids closer than 4 Å; chain copies and alternate locations of one
compound (equal canonical SMILES) are no pair. Fragment and FEP pairs are sampled with
a fixed seed (--pairs per set).

Throughput: pairs per second on one core over the 156 PKA pairs with everything
prepared beforehand: surfalign on prepared surfaces (surfalign.prepare, engine Aligner)
against rdShapeAlign.AlignShapes on shapes from rdShapeAlign.PrepareConformer; median
over --repeats.

    .venv/bin/python scripts/bench_align.py --quick
    .venv/bin/python scripts/bench_align.py --json bench_align.json
    .venv/bin/python scripts/bench_align.py --sets pka,partial,partial_all \\
        --tools surfalign --option max_normal_angle=60

The surfalign pipeline is pose-invariant (points move with the molecule): --seed 7
instead of the default gave the same PKA and partial figures for every tool. A change
of a few pairs between code versions or options is within what any perturbation of the
points does (one pair of 156 is 0.006).
"""

from __future__ import annotations

import argparse
import datetime
import gzip
import hashlib
import json
import os
import pickle
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")      # per-core figures

import numpy as np
from rdkit import Chem, RDLogger, rdBase
from rdkit.Chem import BRICS, AllChem, rdMolAlign, rdShapeAlign
from rdkit.Geometry import Point3D

import surfalign
from surfalign import align_defaults, prepare
from surfalign import align as surfalign_align
from surfalign.align import _split_options     # the API's rule: preparation vs matching
from surfalign.files import write_json
from surfalign.views import sd_record     # the record as surfalign writes it

# scripts/ is on sys.path when a script runs
from bench_common import (CCDC, DATA, enrichment, machine, median, parse_option,  # noqa: E402
                          random_motion, roc_auc, shape_align, versions)

RDLogger.DisableLog("rdApp.*")

PKA = DATA / "rdkit_testdata_alignment" / "P17612_PKA_crystal_ligands.sdf"
BZR = DATA / "rdkit_testdata_alignment" / "bzr_data.sdf"
MAC1 = DATA / "fragmenstein_mac1_hits" / "mac1_mols"
EV = DATA / "xchem_fragment_hits_enterovirus"
FEP = DATA / "fep_plus_benchmark_congeneric" / "jacs_set"
FEP_SERIES = ("tyk2", "cdk2", "p38", "thrombin_core", "ptp1b", "bace")
DUDE = DATA / "dude_fabp4" / "fabp4"

ALL_SETS = ("self", "pka", "mac1", "ev", "fep", "bzr", "partial", "partial_all",
            "self_ccdc", "fragments", "conformers", "dude", "fragment_screen")
POSE_TOP = 5        # surfalign poses kept per pair: rank 1 and the best of these
ALL_TOOLS = ("surfalign", "shape", "color", "o3a")
TOOL_LABELS = {"surfalign": "surfalign", "shape": "rdShapeAlign shape",
               "color": "rdShapeAlign color", "o3a": "O3A"}
THRESHOLDS = {"self": 0.5, "partial": 1.0, "fragments": 1.0, "conformers": 0.5}
SAME_SITE = 4.0     # Å between centroids


# ------------------------------------------------------------------------- molecules

def read(path) -> list:
    """(name, RDKit Mol with hydrogens) of each readable record, as surfalign reads it."""
    out = []
    for record in surfalign.read_molecules(str(path)):
        if isinstance(record, surfalign.RecordError) or record.mol is None:
            continue
        out.append((record.name, record.mol))
    return out


def heavy_centroid(mol) -> np.ndarray:
    xyz = mol.GetConformer().GetPositions()
    heavy = [a.GetIdx() for a in mol.GetAtoms() if a.GetAtomicNum() > 1]
    return xyz[heavy].mean(axis=0)


def canonical(mol) -> str:
    try:
        return Chem.MolToSmiles(Chem.RemoveHs(mol))
    except Exception:       # noqa: BLE001
        return Chem.MolToSmiles(mol)


def random_pose(mol, rng) -> Chem.Mol:
    """A copy of mol turned by a uniformly random rotation about its centroid and moved
    (bench_common.random_motion)."""
    rot, shift = random_motion(rng)
    xyz = mol.GetConformer().GetPositions()
    c = xyz.mean(axis=0)
    return with_positions(mol, (xyz - c) @ rot.T + c + shift)


def with_positions(mol, xyz) -> Chem.Mol:
    """A copy of mol with its conformer's atoms at xyz (n, 3)."""
    out = Chem.Mol(mol)
    conf = out.GetConformer()
    for i, p in enumerate(xyz):
        conf.SetAtomPosition(i, Point3D(*map(float, p)))
    return out


def heavy_rmsd(aligned, truth) -> float:
    """Symmetry-aware heavy-atom RMSD without fitting."""
    try:
        return float(rdMolAlign.CalcRMS(Chem.RemoveHs(aligned, sanitize=False),
                                        Chem.RemoveHs(truth, sanitize=False)))
    except Exception:       # noqa: BLE001 - e.g. no substructure match after a bad read
        a = aligned.GetConformer().GetPositions()
        b = truth.GetConformer().GetPositions()
        heavy = [x.GetIdx() for x in truth.GetAtoms() if x.GetAtomicNum() > 1]
        return float(np.sqrt(((a[heavy] - b[heavy]) ** 2).sum(1).mean()))


# ------------------------------------------------------------------------- the sets

class Case:
    def __init__(self, set_name, label, ref, truth, threshold, key, probe=None, offset=0.0):
        self.set_name, self.label = set_name, label
        self.ref, self.truth = ref, truth            # crystal reference, probe's true pose
        self.threshold = threshold
        self.key = key                               # for the random pose and the cache
        self.probe = probe      # the probe as given to every tool (None: truth, moved)
        self.offset = offset    # Å subtracted from the RMSD before the threshold


def pka_ligands():
    return read(PKA)


def set_self(ligands):
    return [Case("self", f"{n}", m, m, THRESHOLDS["self"], f"self/{n}") for n, m in ligands]


def set_pka(ligands, set_name="pka"):
    return [Case(set_name, f"{a}<-{b}", ma, mb, 2.0, f"{set_name}/{a}/{b}")
            for a, ma in ligands for b, mb in ligands if a != b]


def set_bzr():
    return set_pka(read(BZR), "bzr")


def same_site_pairs(entries, rng, n_pairs, set_name):
    """Ordered pairs of (name, mol, group) with the same group, centroids < 4 Å apart and
    different compounds; a fixed-seed sample of n_pairs."""
    cen = [heavy_centroid(m) for _, m, _ in entries]
    smi = [canonical(m) for _, m, _ in entries]
    pairs = []
    for i, (a, ma, ga) in enumerate(entries):
        for j, (b, mb, gb) in enumerate(entries):
            if i == j or ga != gb or smi[i] == smi[j]:
                continue
            if np.linalg.norm(cen[i] - cen[j]) < SAME_SITE:
                pairs.append((i, j))
    if n_pairs and len(pairs) > n_pairs:
        pick = rng.choice(len(pairs), size=n_pairs, replace=False)
        pairs = [pairs[k] for k in sorted(pick)]
    return [Case(set_name, f"{entries[i][0]}<-{entries[j][0]}", entries[i][1], entries[j][1],
                 2.0, f"{set_name}/{entries[i][2]}/{entries[i][0]}/{entries[j][0]}")
            for i, j in pairs], len(entries)


def set_mac1(rng, n_pairs):
    entries = []
    for path in sorted(MAC1.glob("*.mol")):
        for name, mol in read(path):
            entries.append((path.stem, mol, "mac1"))
    return same_site_pairs(entries, rng, n_pairs, "mac1")[0]


def set_ev(rng, n_pairs):
    entries = []
    for target, files in (("EV-A71_2A", ("clean_hits_iter1.sdf", "clean_hits_iter2.sdf")),
                          ("EV-D68_3C", ("hits.sdf",))):
        for f in files:
            for name, mol in read(EV / target / f):
                entries.append((name, mol, target))
    return same_site_pairs(entries, rng, n_pairs, "ev")[0]


def set_fep(rng, n_pairs, series=FEP_SERIES):
    cases = []
    per_series = max(1, n_pairs // len(series)) if n_pairs else 0
    for s in series:
        ligands = read(FEP / f"{s}_ligands.sdf")
        seen, unique = set(), []
        for name, mol in ligands:            # one record per ligand name
            if name not in seen:
                seen.add(name)
                unique.append((name, mol))
        pairs = [(i, j) for i in range(len(unique)) for j in range(len(unique)) if i != j]
        if per_series and len(pairs) > per_series:
            pick = rng.choice(len(pairs), size=per_series, replace=False)
            pairs = [pairs[k] for k in sorted(pick)]
        cases += [Case("fep", f"{s}:{unique[i][0]}<-{unique[j][0]}", unique[i][1],
                       unique[j][1], 2.0, f"fep/{s}/{unique[i][0]}/{unique[j][0]}")
                  for i, j in pairs]
    return cases


def ring_system_fragments(mol, min_heavy=6):
    """Each ring system (rings sharing atoms) of mol with its first acyclic substituent
    atoms (and what those carry by double or triple bonds: C=O, C=N, C#N), cut out with
    the parent's coordinates; cut single bonds (to the rest of the chain, or to another
    ring system) are capped with hydrogens along the bond. Fragments of fewer than
    min_heavy heavy atoms, or within 3 of the whole, are left out. Largest first."""
    rings = [set(r) for r in mol.GetRingInfo().AtomRings()]
    systems = []
    for r in rings:
        merged = [s for s in systems if s & r]
        for s in merged:
            systems.remove(s)
            r = r | s
        systems.append(r)
    n_heavy = mol.GetNumHeavyAtoms()
    out = []
    for system in systems:
        keep = set(system)
        for i in system:
            for nb in mol.GetAtomWithIdx(i).GetNeighbors():
                if nb.GetAtomicNum() > 1 and not nb.IsInRing():
                    keep.add(nb.GetIdx())
        grow = True
        while grow:                           # through acyclic multiple bonds
            grow = False
            for i in list(keep):
                for b in mol.GetAtomWithIdx(i).GetBonds():
                    j = b.GetOtherAtomIdx(i)
                    if j not in keep and not b.IsInRing() and \
                            b.GetBondType() != Chem.BondType.SINGLE:
                        keep.add(j)
                        grow = True
        for i in list(keep):                  # the hydrogens of kept atoms
            for nb in mol.GetAtomWithIdx(i).GetNeighbors():
                if nb.GetAtomicNum() == 1:
                    keep.add(nb.GetIdx())
        heavy = sum(mol.GetAtomWithIdx(i).GetAtomicNum() > 1 for i in keep)
        if heavy < min_heavy or heavy > n_heavy - 3:
            continue
        frag = _cut(mol, keep)
        if frag is not None:
            out.append(frag)
    return sorted(out, key=lambda f: -f.GetNumHeavyAtoms())


def _cut(mol, keep):
    rw = Chem.RWMol(mol)
    conf = rw.GetConformer()
    xyz = mol.GetConformer().GetPositions()
    bond_length = {"C": 1.09, "N": 1.01, "O": 0.96, "S": 1.34}
    for bond in mol.GetBonds():
        i, j = bond.GetBeginAtomIdx(), bond.GetEndAtomIdx()
        if (i in keep) == (j in keep):
            continue
        if i not in keep:
            i, j = j, i
        if bond.GetBondType() != Chem.BondType.SINGLE:
            return None
        d = xyz[j] - xyz[i]
        length = bond_length.get(mol.GetAtomWithIdx(i).GetSymbol(), 1.09)
        h = rw.AddAtom(Chem.Atom(1))
        rw.AddBond(i, h, Chem.BondType.SINGLE)
        conf.SetAtomPosition(h, Point3D(*map(float, xyz[i] + length * d / np.linalg.norm(d))))
    for idx in sorted(set(range(mol.GetNumAtoms())) - set(keep), reverse=True):
        rw.RemoveAtom(idx)
    frag = rw.GetMol()
    try:
        Chem.SanitizeMol(frag)
    except Exception:       # noqa: BLE001
        return None
    return frag


def set_partial(ligands, every=False):
    """The largest ring-system fragment of each ligand (every=False: set 'partial'),
    or all of them (set 'partial_all')."""
    name_of_set = "partial_all" if every else "partial"
    cases = []
    for name, mol in ligands:
        fragments = ring_system_fragments(mol)
        for k, frag in enumerate(fragments if every else fragments[:1]):
            cases.append(Case(name_of_set, f"{name}<-ring{k + 1}({frag.GetNumHeavyAtoms()})",
                              mol, frag, THRESHOLDS["partial"], f"partial/{name}/{k}"))
    return cases


def ccdc_ligands(n, rng):
    """A seeded sample of n readable CCDC ligands (name, Mol with hydrogens)."""
    paths = sorted(CCDC.glob("*.mol2"))
    out = []
    for k in rng.permutation(len(paths)):
        records = read(paths[k])
        if records:
            out.append((paths[k].name.split("_ligand")[0], records[0][1]))
        if len(out) == n:
            break
    return out


def set_self_ccdc(ligands, rng, folder):
    """Each ligand moved, written to an SDF file and read back as surfalign reads it."""
    cases = []
    for name, mol in ligands:
        path = Path(folder) / f"{name}_moved.sdf"
        # as surfalign writes a record: a ligand it read unsanitised (RDKit cannot
        # sanitise it) so that surfalign reads it back as it read the ligand
        path.write_text(sd_record(random_pose(mol, rng)))
        moved = read(path)[0][1]
        cases.append(Case("self_ccdc", name, mol, mol, THRESHOLDS["self"],
                          f"self_ccdc/{name}", probe=moved))
    return cases


def brics_fragments(mol, min_heavy=8, max_fraction=0.6, max_units=3):
    """Connected unions of one to max_units BRICS units of mol (hydrogens kept), with
    min_heavy heavy atoms up to max_fraction of the parent's, as atom index sets."""
    heavy = [a.GetIdx() for a in mol.GetAtoms() if a.GetAtomicNum() > 1]
    cut = {frozenset(b) for b, _ in BRICS.FindBRICSBonds(mol)}
    unit = {}                                       # heavy atom -> BRICS unit
    for start in heavy:
        if start in unit:
            continue
        stack, u = [start], len(set(unit.values()))
        while stack:
            i = stack.pop()
            if i in unit:
                continue
            unit[i] = u
            for nb in mol.GetAtomWithIdx(i).GetNeighbors():
                j = nb.GetIdx()
                if nb.GetAtomicNum() > 1 and j not in unit and frozenset((i, j)) not in cut:
                    stack.append(j)
    n_units = len(set(unit.values()))
    members = [[i for i in heavy if unit[i] == u] for u in range(n_units)]
    links = {u: set() for u in range(n_units)}
    for b in cut:
        i, j = tuple(b)
        links[unit[i]].add(unit[j])
        links[unit[j]].add(unit[i])
    found, frontier = set(), {frozenset([u]) for u in range(n_units)}
    for _ in range(max_units):
        found |= frontier
        frontier = {f | {v} for f in frontier for u in f for v in links[u] if v not in f}
    out = []
    limit = max_fraction * len(heavy)
    for f in sorted(found, key=sorted):
        atoms = {i for u in f for i in members[u]}
        if min_heavy <= len(atoms) <= limit:
            out.append(atoms)
    return out


def set_fragments(ligands, rng, n_fragments, per_parent=3):
    cases = []
    for name, mol in ligands:
        frags = []
        for atoms in brics_fragments(mol):
            keep = set(atoms)
            for i in atoms:
                keep |= {nb.GetIdx() for nb in mol.GetAtomWithIdx(i).GetNeighbors()
                         if nb.GetAtomicNum() == 1}
            frag = _cut(mol, keep)
            if frag is not None:
                frags.append(frag)
        for k in sorted(rng.permutation(len(frags))[:per_parent]):
            f = frags[k]
            cases.append(Case("fragments", f"{name}<-brics{k}({f.GetNumHeavyAtoms()})", mol,
                              f, THRESHOLDS["fragments"], f"fragments/{name}/{k}"))
        if len(cases) >= n_fragments:
            break
    return cases[:n_fragments]


def set_conformers(ligands, seed):
    """Two seeded ETKDG conformers per ligand: the second (posed at random by run_set)
    onto the first; offset is their best rigid superposition's RMSD."""
    cases = []
    for name, mol in ligands:
        m = Chem.Mol(mol)
        m.RemoveAllConformers()
        params = AllChem.ETKDGv3()
        params.randomSeed = seed
        try:
            ids = list(AllChem.EmbedMultipleConfs(m, 2, params))
        except Exception:       # noqa: BLE001
            ids = []
        if len(ids) < 2:
            continue
        first, second = Chem.Mol(m, confId=ids[0]), Chem.Mol(m, confId=ids[1])
        for x, cid in ((first, ids[0]), (second, ids[1])):
            keep = x.GetConformer(cid)
            for c in [c.GetId() for c in x.GetConformers() if c.GetId() != cid]:
                x.RemoveConformer(c)
            keep.SetId(0)
        best = rdMolAlign.GetBestRMS(Chem.RemoveHs(Chem.Mol(second)), Chem.RemoveHs(first))
        cases.append(Case("conformers", name, first, first, THRESHOLDS["conformers"],
                          f"conformers/{name}", probe=None, offset=best))
        cases[-1].moving = second
    return cases


def set_cases(name, ligands, rng, *, seed, n_pairs, n_ligands, n_fragments, scratch,
              quick=False) -> list:
    """The cases of one pose set (not dude or fragment_screen), sampled with rng, the
    set's own generator (np.random.default_rng([seed, hash_key(name)])): so a set picked
    alone, or by another script, gets the same pairs."""
    if name == "self":
        return set_self(ligands)
    if name == "pka":
        cases = set_pka(ligands)
        if quick:
            pick = np.random.default_rng(seed).choice(len(cases), 30, replace=False)
            cases = [cases[k] for k in sorted(pick)]
        return cases
    if name == "mac1":
        return set_mac1(rng, n_pairs)
    if name == "ev":
        return set_ev(rng, n_pairs)
    if name == "fep":
        return set_fep(rng, n_pairs)
    if name == "bzr":
        return set_bzr()
    if name == "self_ccdc":
        return set_self_ccdc(ccdc_ligands(n_ligands, rng), rng, scratch)
    if name == "fragments":
        return set_fragments(ccdc_ligands(len(list(CCDC.glob("*.mol2"))), rng), rng,
                             n_fragments)
    if name == "conformers":
        return set_conformers(ccdc_ligands(n_ligands, rng), seed)
    return set_partial(ligands, every=name == "partial_all")


def dude_molecules(rng, n_decoys):
    """(crystal ligand, [(name, Mol, is_active)]): every active (first record per name)
    and a seeded sample of n_decoys decoys, as given (one conformer each)."""
    out = []
    with tempfile.TemporaryDirectory() as tmp:
        for label, active in (("actives_final", True), ("decoys_final", False)):
            path = Path(tmp) / f"{label}.mol2"
            path.write_bytes(gzip.decompress((DUDE / f"{label}.mol2.gz").read_bytes()))
            seen, mols = set(), []
            for name, mol in read(path):
                if name not in seen:
                    seen.add(name)
                    mols.append((name, mol, active))
            if not active and n_decoys and len(mols) > n_decoys:
                mols = [mols[k] for k in sorted(rng.choice(len(mols), n_decoys, replace=False))]
            out += mols
    return read(DUDE / "crystal_ligand.mol2")[0][1], out


# ------------------------------------------------------------------------- the tools

class SurfalignTool:
    """options: engine options by name, preparation ones (surface_hydrogens, ...) used
    to prepare, the rest to match (prepared molecules are checked against them)."""

    def __init__(self, options, spacing, cache_dir=None, resample=None):
        # --option top_k=K keeps K poses per pair instead of POSE_TOP (K = 1: what
        # `align --top 1` and `screen` keep); the API takes it as top
        self.options = {k: v for k, v in options.items() if k != "top_k"}
        self.top = int(options.get("top_k", POSE_TOP))
        self.prepare_options = _split_options(self.options)[0]
        self.spacing = spacing
        self.cache_dir = Path(cache_dir) if cache_dir else None
        self.resample = resample
        self._refs = {}

    def _jittered(self, key, mol):
        """mol, or with --resample S a copy whose every coordinate is moved by up to
        ±RESAMPLE_JITTER Å (seeded by S and key): a change no chemistry sees that gives
        the molecule another draw of its surface points."""
        if self.resample is None:
            return mol
        rng = np.random.default_rng([self.resample, abs(hash_key(key))])
        return with_positions(mol, mol.GetConformer().GetPositions() + rng.uniform(
            -RESAMPLE_JITTER, RESAMPLE_JITTER, (mol.GetNumAtoms(), 3)))

    def _prepared(self, key, mol):
        mol = self._jittered(key, mol)
        if self.cache_dir is None:
            return prepare(mol, spacing=self.spacing, keep_surface=False,
                           **self.prepare_options)
        tag = "".join(f"__{k}={v}" for k, v in sorted(self.prepare_options.items()))
        if self.resample is not None:   # below a mol block's last decimal: named apart
            tag += f"__resample={self.resample}"
        # the molecule itself (atoms and coordinates) names the file too: a case key is
        # the same for every --seed, whose conformers and random poses are not
        digest = hashlib.sha1(Chem.MolToMolBlock(mol, kekulize=False).encode()).hexdigest()[:12]
        path = self.cache_dir / (key.replace("/", "__").replace("<", "_").replace(">", "_")
                                 + f"__d{self.spacing:g}{tag}__{digest}.pkl")
        if path.exists():
            with open(path, "rb") as f:
                return pickle.load(f)
        prepared = prepare(mol, spacing=self.spacing, keep_surface=False,
                           **self.prepare_options)
        path.parent.mkdir(parents=True, exist_ok=True)
        with open(path, "wb") as f:
            pickle.dump(prepared, f)
        return prepared

    def reference(self, case):
        rkey = "ref/" + (case.key if case.set_name in ("self", "self_ccdc", "conformers")
                         else case.key.rsplit("/", 1)[0])
        if rkey not in self._refs:
            self._refs[rkey] = self._prepared(rkey, case.ref)
        return self._refs[rkey]

    def run(self, case, moved):
        """(aligned Mols of the top POSE_TOP poses, rank 1 first, then the paper score's
        rank 1; seconds to prepare the probe and align; seconds to align; the
        Alignments of those top poses); the preparation time is the one measured when
        it was made (a cached surface costs nothing to load, but is not counted as
        free)."""
        ref = self.reference(case)
        probe = self._prepared("probe/" + case.key, moved)
        t_prepare = sum(probe.seconds.values())
        t1 = time.perf_counter()
        result = surfalign_align(ref, probe, top=self.top, **self.options)
        t_align = time.perf_counter() - t1
        # the pose the paper's score would rank first, moved to the front of a copy
        by_paper = sorted(result, key=lambda a: -a.score)[:1] if result else []
        return ([a.aligned_mol() for a in result] + [a.aligned_mol() for a in by_paper],
                t_prepare + t_align, t_align, result)

    def truth_pose(self, case, moved):
        """The Alignment of the probe as prepared for the run, moved onto its true pose
        (case.truth, by the heavy atoms' best superposition over their symmetries: the
        crystal pose, or a conformer's RMSD-optimal overlay), with no search
        (surfalign.score): above rank 1's when a failed pair is the search's miss, below
        when the score prefers the wrong pose."""
        ref = self.reference(case)
        probe = self._prepared("probe/" + case.key, moved)
        _, transform = rdMolAlign.GetBestAlignmentTransform(
            Chem.RemoveHs(moved, sanitize=False), Chem.RemoveHs(case.truth, sanitize=False))[:2]
        return surfalign.score(ref, probe, np.asarray(transform),
                               **_split_options(self.options)[1])


def run_shape(case, moved, colors):
    # the peers get copies of the reference too: RDKit's setup of a molecule stores
    # properties on it, and surfalign, run after them, was given a reference they had
    # touched (a few pairs of a set shared by several pairs differed by the tools run)
    probe, ref = Chem.Mol(moved), Chem.Mol(case.ref)
    t0 = time.perf_counter()
    shape_align(ref, probe, colors)
    t = time.perf_counter() - t0
    return probe, t, t


def run_o3a(case, moved):
    probe, ref = Chem.Mol(moved), Chem.Mol(case.ref)     # copies, as run_shape's
    t0 = time.perf_counter()
    try:
        rdMolAlign.GetO3A(probe, ref).Align()
    except Exception:       # noqa: BLE001 - MMFF typing can fail on odd fragments
        return None, time.perf_counter() - t0, time.perf_counter() - t0
    t = time.perf_counter() - t0
    # its pose on the probe as given: the MMFF setup sanitized the copy by MMFF's
    # aromaticity, which the RMSD's symmetry matching against the truth as read would
    # not match as the other tools' poses match
    aligned = Chem.Mol(moved)
    conformer = aligned.GetConformer()
    for i, xyz in enumerate(probe.GetConformer().GetPositions()):
        conformer.SetAtomPosition(i, xyz.tolist())
    return aligned, t, t


def probe_pose(case, seed):
    """The probe every tool is given for a case: case.probe, or the moving molecule (the
    truth unless the case names another) at a random pose seeded by the case's key, so
    that every script that runs a case runs the same pose."""
    if case.probe is not None:
        return case.probe
    rng = np.random.default_rng([seed, abs(hash_key(case.key))])
    return random_pose(getattr(case, "moving", case.truth), rng)


# Å: the last decimal a mol block keeps; far below anything chemical, yet enough to
# give a surface another sampling (README, "Resampled draws")
RESAMPLE_JITTER = 5e-5

# The scores compared at rank 1 and at the true pose: the rank score first (similarity,
# or tversky with rank_by_tversky), then the terms it is the weighted mean of.
TRUTH_TERMS = ("rank_score", "surface_similarity", "volume_similarity", "colour_similarity")


def run_set(cases, tools, surf, seed, progress=True, poses_out=None):
    """Per tool: list of (rmsd of rank 1, seconds incl. preparation, seconds of
    alignment, best rmsd of the top POSE_TOP poses: surfalign's, others rank 1's).
    poses_out: a text file that gets one JSON line per surfalign pose (set, pair, rank,
    every score term, rmsd_to_truth: its RMSD less the case's offset, success)."""
    results = {t: [] for t in tools}
    for n, case in enumerate(cases):
        moved = probe_pose(case, seed)
        for tool in tools:
            if tool == "surfalign":
                poses, t_all, t_align, alignments = surf.run(case, moved)
                rmsds = [heavy_rmsd(p, case.truth) for p in poses] or [float("inf")] * 2
                if poses_out is not None:
                    for a, r in zip(alignments, rmsds):
                        row = {"set": case.set_name, "pair": case.label,
                               **a.to_dict(matched=False),
                               "rmsd_to_truth": round(r - case.offset, 4),
                               "success": bool(r - case.offset <= case.threshold)}
                        row.pop("transform")
                        poses_out.write(json.dumps(row) + "\n")
                # rank 1 by the final score, ..., and last rank 1 by the paper's score;
                # then, per TRUTH_TERMS, the scores of rank 1 and of the true pose
                ranked = "tversky" if surf.options.get("rank_by_tversky") else "similarity"
                truth = surf.truth_pose(case, moved)
                terms = [ranked, *TRUTH_TERMS[1:]]
                first = [getattr(alignments[0], t) if alignments else 0.0 for t in terms]
                results[tool].append((rmsds[0], t_all, t_align, min(rmsds), rmsds[-1],
                                      first, [getattr(truth, t) for t in terms]))
                continue
            if tool == "shape":
                aligned, t_all, t_align = run_shape(case, moved, colors=False)
            elif tool == "color":
                aligned, t_all, t_align = run_shape(case, moved, colors=True)
            else:
                aligned, t_all, t_align = run_o3a(case, moved)
            rmsd = heavy_rmsd(aligned, case.truth) if aligned is not None else float("inf")
            results[tool].append((rmsd, t_all, t_align, rmsd))
        if progress and sys.stderr.isatty():
            sys.stderr.write(f"\r  {cases[0].set_name}: {n + 1}/{len(cases)}")
            sys.stderr.flush()
    if progress and sys.stderr.isatty():
        sys.stderr.write("\r\033[K")
    return results


def hash_key(key: str) -> int:
    """A stable (not per-process salted) hash of a case key, for its random pose."""
    h = 1469598103934665603
    for ch in key.encode():
        h = ((h ^ ch) * 1099511628211) % (1 << 61)
    return h


def throughput(ligands, options, spacing, repeats):
    """Pairs per second over all ordered PKA pairs, everything prepared beforehand. The
    tools take turns within each repeat, so a change of the machine's load between
    repeats moves them alike; median over the repeats."""
    mols = [m for _, m in ligands]
    preparation, matching = _split_options(options)
    prepared = [prepare(m, spacing=spacing, keep_surface=False, **preparation) for m in mols]
    pairs = [(i, j) for i in range(len(mols)) for j in range(len(mols)) if i != j]
    opts = dict(matching)
    opts["top_k"] = 1
    times = {"surfalign": [], "shape": [], "color": []}
    for _ in range(repeats):
        aligners = [surfalign._engine.Aligner(p.descriptor(), **opts) for p in prepared]
        descriptors = [p.descriptor() for p in prepared]
        t0 = time.perf_counter()
        for i, j in pairs:
            aligners[i].align(descriptors[j])
        times["surfalign"].append(time.perf_counter() - t0)
        for label, use_colors, opt_param in (("shape", False, 1.0), ("color", True, 0.5)):
            opts_shape = rdShapeAlign.ShapeInputOptions()
            opts_shape.useColors = use_colors
            refs = [rdShapeAlign.PrepareConformer(m, -1, opts_shape) for m in mols]
            probes = {(i, j): rdShapeAlign.PrepareConformer(mols[j], -1, opts_shape)
                      for i, j in pairs}
            t0 = time.perf_counter()
            for i, j in pairs:
                rdShapeAlign.AlignShapes(refs[i], probes[(i, j)], opt_param)
            times[label].append(time.perf_counter() - t0)
    out = {label: len(pairs) / median(t) for label, t in times.items()}
    out["ratio_per_repeat"] = [s / a for s, a in zip(times["shape"], times["surfalign"])]
    return out


# ------------------------------------------------------------------------- reporting


def summarise(cases, results, threshold):
    """Per tool: success of rank 1 (and of the best of the top POSE_TOP poses), median
    and largest RMSD (less each case's offset: the excess for conformers), times."""
    out = {"n": len(cases), "threshold": threshold, "tools": {}}
    limit = np.array([c.threshold for c in cases])
    offset = np.array([c.offset for c in cases])
    for tool, rows in results.items():
        rmsd = np.array([r[0] for r in rows]) - offset
        best = np.array([r[3] for r in rows]) - offset
        paper = np.array([r[4] if len(r) > 4 else r[0] for r in rows]) - offset
        ok = rmsd <= limit
        if tool == "surfalign" and rows:
            # where a miss lies: the true pose scored above rank 1 (the search did not
            # reach it) or below it (the score prefers the pose found)
            gap = np.array([np.subtract(r[6], r[5]) for r in rows])    # (pairs, terms)
            above = gap[:, 0] > 0
            out["truth"] = {"failed_search": int((~ok & above).sum()),
                            "failed_ranking": int((~ok & ~above).sum()),
                            "placed_truth_above": int((ok & above).sum()),
                            "median_truth_minus_rank1_of_failed": float(
                                np.median(gap[~ok, 0])) if (~ok).any() else None,
                            "median_truth_minus_rank1_of_failed_by_term": {
                                t: float(np.median(gap[~ok, k])) if (~ok).any() else None
                                for k, t in enumerate(TRUTH_TERMS)}}
        out["tools"][tool] = {
            "success": float(ok.mean()) if len(ok) else None,
            "n_success": int(ok.sum()),
            "success_top5": float((best <= limit).mean()) if len(best) else None,
            "success_paper_rank1": float((paper <= limit).mean()) if len(paper) else None,
            "median_rmsd": float(np.median(rmsd)) if len(rmsd) else None,
            "max_rmsd": float(np.max(rmsd)) if len(rmsd) else None,
            "median_seconds": float(np.median([r[1] for r in rows])) if rows else None,
            "median_seconds_align": float(np.median([r[2] for r in rows])) if rows else None,
            "rmsd": [round(float(x), 3) if np.isfinite(x) else None for x in rmsd],
        }
    out["labels"] = [c.label for c in cases]
    return out


def print_table(summary, tools, tput, dude=None, fragment_screen=None):
    head = f"{'set':<11} {'pairs':>5} {'<Å':>4}  " + "  ".join(
        f"{TOOL_LABELS[t][:18]:>18}" for t in tools)
    if "surfalign" in tools:
        head += f"  {'top 5':>6}  {'by paper':>8}  {'median Å':>8}  {'max Å':>6}"
    print("\nsuccess fraction of rank 1 (heavy-atom RMSD to the crystal/modelled pose "
          "within <Å; conformers: the excess over the best rigid fit); surfalign: also the "
          "best of its top 5, its rank 1 by the paper's score, its median and largest RMSD")
    print(head)
    for name, s in summary.items():
        row = f"{name:<11} {s['n']:>5} {s['threshold']:>4.1f}  "
        row += "  ".join(f"{s['tools'][t]['success']:>18.2f}" if s['tools'][t]['success']
                         is not None else f"{'-':>18}" for t in tools)
        if "surfalign" in tools and s["tools"]["surfalign"]["success"] is not None:
            sa = s["tools"]["surfalign"]
            row += (f"  {sa['success_top5']:>6.2f}  {sa['success_paper_rank1']:>8.2f}  "
                    f"{sa['median_rmsd']:>8.3f}  {sa['max_rmsd']:>6.2f}")
        print(row)
    if "surfalign" in tools and any("truth" in s for s in summary.values()):
        print("\nsurfalign's misses: the true pose (crystal, or the RMSD-optimal overlay), "
              "scored where it lies, above rank 1 (search) or below it (ranking)")
        print(f"{'set':<11} {'missed':>6} {'search':>6} {'ranking':>7} "
              f"{'truth - rank 1':>14} {'placed, truth above':>19}")
        for name, s in summary.items():
            t = s.get("truth")
            if t:
                d = t["median_truth_minus_rank1_of_failed"]
                print(f"{name:<11} {t['failed_search'] + t['failed_ranking']:>6} "
                      f"{t['failed_search']:>6} {t['failed_ranking']:>7} "
                      f"{'-' if d is None else format(d, '+.3f'):>14} "
                      f"{t['placed_truth_above']:>19}")
    if dude:
        print(f"\nDUD-E FABP4: crystal ligand against {dude['n_actives']} actives and "
              f"{dude['n_decoys']} decoys")
        print(f"{'score':<28} {'ROC AUC':>8} {'EF1%':>6}")
        for label, v in dude["scores"].items():
            print(f"{label:<28} {v['auc']:>8.3f} {v['ef1']:>6.1f}")
    if fragment_screen:
        print(f"\nfragment library: {fragment_screen['n_fragments']} fragments ranked against "
              f"each of their {fragment_screen['n_parents']} parents; ROC AUC of the "
              "parent's own fragments")
        print(f"{'score':<36} {'median AUC':>10} {'mean AUC':>9}")
        for label, v in fragment_screen["scores"].items():
            print(f"{label:<36} {v['median_auc']:>10.3f} {v['mean_auc']:>9.3f}")
    if "surfalign" in tools:
        print("\nmedian milliseconds per pair; ratio = tool / surfalign's alignment "
              "(surfalign: + preparing the probe's surface, points and properties)")
        print(f"{'set':<11} {'surfalign prep':>14} " +
              "  ".join(f"{TOOL_LABELS[t][:18]:>18}" for t in tools))
        for name, s in summary.items():
            sa_tool = s["tools"]["surfalign"]
            base = sa_tool["median_seconds_align"]
            prep = sa_tool["median_seconds"] - base
            cells = []
            for t in tools:
                v = s["tools"][t]["median_seconds_align"]
                cells.append(f"{1e3 * v:>8.2f} ({v / base:>5.2f}x)" if base else
                             f"{1e3 * v:>18.2f}")
            print(f"{name:<11} {1e3 * prep:>14.1f} " + "  ".join(f"{c:>18}" for c in cells))
    if tput:
        print("\nthroughput on prepared inputs, one core (156 PKA pairs, median of repeats)")
        for t, v in tput.items():
            if t in TOOL_LABELS:
                print(f"  {TOOL_LABELS[t]:<20} {v:>8.1f} pairs/s")
        print("  surfalign / rdShapeAlign shape per repeat: " +
              ", ".join(f"{r:.2f}" for r in tput["ratio_per_repeat"]))
        if "surfalign" in tput and "shape" in tput:
            print(f"  surfalign / rdShapeAlign shape: {tput['surfalign'] / tput['shape']:.2f}")


def run_dude(surf, rng, n_decoys, tools):
    """Scores of every tool for the crystal ligand against actives and decoys."""
    crystal, mols = dude_molecules(rng, n_decoys)
    active = [a for _, _, a in mols]
    scores = {}
    if "surfalign" in tools:
        ref = surf._prepared("ref/dude/crystal", crystal)
        aligner = surfalign.Aligner(ref, top=surf.top, **surf.options)
        terms = ("similarity", "tversky", "surface_similarity", "volume_similarity",
                 "colour_similarity")
        rank1 = {t: [] for t in terms}
        paper = []
        for name, mol, _ in mols:
            poses = aligner.align(surf._prepared(f"probe/dude/{name}", mol))
            for t in terms:
                rank1[t].append(getattr(poses[0], t) if poses else 0.0)
            paper.append(max((p.score for p in poses), default=0.0))
        for t in terms:
            scores[f"surfalign {t.replace('_', ' ')}"] = rank1[t]
        scores["surfalign paper score (best)"] = paper
    for tool, colors in (("shape", False), ("color", True)):
        if tool not in tools:
            continue
        vals = [shape_align(crystal, Chem.Mol(mol), colors) for _, mol, _ in mols]
        scores[f"rdShapeAlign {'colour combo/2' if colors else 'shape'}"] = vals
    return {"n_actives": int(sum(active)), "n_decoys": int(len(active) - sum(active)),
            "scores": {k: {"auc": roc_auc(v, active), "ef1": enrichment(v, active)}
                       for k, v in scores.items()}}


def run_fragment_screen(cases, surf, seed, tools):
    """The fragments set as a library: every parent the query in turn, all fragments
    (the random poses run_set gives them) ranked against it; per tool and score the ROC
    AUC of the parent's own fragments, median and mean over the parents."""
    parents = {}                # parent's name -> its first case (whose ref is the parent)
    probes = []                 # (parent's name, case, the pose run_set gives the fragment)
    for c in cases:
        parent = c.key.split("/")[1]
        parents.setdefault(parent, c)
        probes.append((parent, c, probe_pose(c, seed)))
    scores = {}
    if "surfalign" in tools:
        prepared = [surf._prepared("probe/" + c.key, m) for _, c, m in probes]
        for label, extra, field in (
                ("surfalign similarity", {}, "similarity"),
                ("surfalign tversky (rank_by_tversky)", {"rank_by_tversky": True}, "tversky")):
            per_parent = []
            for name, case in parents.items():
                aligner = surfalign.Aligner(surf.reference(case), top=1,
                                            **{**surf.options, **extra})
                vals = []
                for p in prepared:
                    poses = aligner.align(p)
                    vals.append(getattr(poses[0], field) if poses else 0.0)
                per_parent.append(roc_auc(vals, [n == name for n, _, _ in probes]))
            scores[label] = per_parent
    for tool, colors in (("shape", False), ("color", True)):
        if tool not in tools:
            continue
        per_parent = []
        for name, case in parents.items():
            vals = [shape_align(case.ref, Chem.Mol(mol), colors) for _, _, mol in probes]
            per_parent.append(roc_auc(vals, [n == name for n, _, _ in probes]))
        scores[f"rdShapeAlign {'colour combo/2' if colors else 'shape'}"] = per_parent
    return {"n_parents": len(parents), "n_fragments": len(probes),
            "scores": {k: {"median_auc": median(v), "mean_auc": float(np.mean(v)),
                           "auc": [round(float(x), 4) for x in v]}
                       for k, v in scores.items()}}


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter,
                                epilog="example:\n  .venv/bin/python scripts/bench_align.py "
                                       "--quick --json bench.json")
    p.add_argument("--sets", default=",".join(ALL_SETS),
                   help=f"comma-separated, from {','.join(ALL_SETS)} (default all)")
    p.add_argument("--tools", default=",".join(ALL_TOOLS),
                   help=f"comma-separated, from {','.join(ALL_TOOLS)} (default all)")
    p.add_argument("--quick", action="store_true",
                   help="a small sample: 30 PKA pairs, 10 pairs per fragment set, "
                        "1 repeat")
    p.add_argument("--pairs", type=int, default=120,
                   help="pairs sampled per fragment set and in total over the FEP+ "
                        "series (default 120)")
    p.add_argument("--ligands", type=int, default=50,
                   help="CCDC ligands of self_ccdc and conformers (default 50)")
    p.add_argument("--fragments", type=int, default=100,
                   help="BRICS fragments of the fragments set (default 100)")
    p.add_argument("--decoys", type=int, default=500,
                   help="DUD-E decoys sampled (default 500; 0: all 2,750)")
    p.add_argument("--repeats", type=int, default=3, help="throughput repeats (median)")
    p.add_argument("--no-throughput", action="store_true")
    p.add_argument("--seed", type=int, default=20260822, help="poses and pair samples")
    p.add_argument("--spacing", type=float, default=2.0, help="surfalign point spacing, Å")
    p.add_argument("--option", type=parse_option, action="append", default=[],
                   metavar="NAME=VALUE",
                   help="a surfalign engine option, matching or preparation (such as "
                        "surface_hydrogens=false; repeatable)")
    p.add_argument("--alpha", type=float, help="surfalign alpha (= --option alpha=A)")
    p.add_argument("--d-max", type=float, help="surfalign d_max (= --option d_max=D)")
    p.add_argument("--resample", type=int, metavar="S",
                   help="surfalign: every molecule's coordinates moved by up to "
                        f"±{RESAMPLE_JITTER:g} Å (seeded by S) before it is prepared: "
                        "another draw of every surface's points, the same molecules and poses")
    p.add_argument("--cache", metavar="DIR",
                   help="keep prepared surfalign surfaces in DIR between runs (tuning; "
                        "empty DIR when the surface, points or properties code changes)")
    p.add_argument("--json", metavar="FILE", help="write the record as JSON")
    p.add_argument("--poses", metavar="FILE",
                   help="write every surfalign pose of the pose sets (top 5 per pair) with "
                        "its RMSD and score terms, one JSON line each")
    args = p.parse_args(argv)

    sets = [s for s in args.sets.split(",") if s]
    tools = [t for t in args.tools.split(",") if t]
    for s in sets:
        if s not in ALL_SETS:
            p.error(f"unknown set {s}")
    for t in tools:
        if t not in ALL_TOOLS:
            p.error(f"unknown tool {t}")
    # the preparation options the script sets itself (keep_surface off, the cache file
    # named by --spacing): given again they reached prepare() twice, a TypeError
    for own, how in (("spacing", "give --spacing D"), ("keep_surface", "always off here")):
        if own in dict(args.option):
            p.error(f"--option {own}: {how}, not an --option")
    if not PKA.exists():
        print(f"bench_align: needs the shared data ({DATA}); not found", file=sys.stderr)
        return 2
    options = dict(args.option)
    if args.alpha is not None:
        options["alpha"] = args.alpha
    if args.d_max is not None:
        options["d_max"] = args.d_max
    effective = {**align_defaults(), **options} if "surfalign" in tools else options
    n_pairs = 10 if args.quick else args.pairs
    repeats = 1 if args.quick else args.repeats
    ligands = pka_ligands()
    surf = SurfalignTool(options, args.spacing, args.cache, args.resample)

    summary = {}
    dude = None
    fragment_screen = None
    poses_out = open(args.poses, "w") if args.poses else None
    n_ligands = 10 if args.quick else args.ligands
    n_fragments = 10 if args.quick else args.fragments
    scratch = tempfile.TemporaryDirectory()
    t_start = time.time()
    for name in sets:
        # each set samples with its own generator: a set picked alone gets the same pairs
        rng = np.random.default_rng([args.seed, hash_key(name)])
        if name == "fragment_screen":
            t0 = time.time()
            frng = np.random.default_rng([args.seed, hash_key("fragments")])  # its pairs
            fragments = set_cases("fragments", ligands, frng, seed=args.seed,
                                  n_pairs=n_pairs, n_ligands=n_ligands,
                                  n_fragments=n_fragments, scratch=scratch.name)
            fragment_screen = run_fragment_screen(fragments, surf, args.seed, tools)
            fragment_screen["seconds"] = time.time() - t0
            print(f"fragment_screen: {fragment_screen['n_parents']} parents "
                  f"({fragment_screen['seconds']:.0f} s)", file=sys.stderr, flush=True)
            continue
        if name == "dude":
            t0 = time.time()
            dude = run_dude(surf, rng, args.decoys, tools)
            dude["seconds"] = time.time() - t0
            print(f"dude: {dude['n_actives']} actives, {dude['n_decoys']} decoys "
                  f"({dude['seconds']:.0f} s)", file=sys.stderr, flush=True)
            continue
        cases = set_cases(name, ligands, rng, seed=args.seed, n_pairs=n_pairs,
                          n_ligands=n_ligands, n_fragments=n_fragments,
                          scratch=scratch.name, quick=args.quick)
        t0 = time.time()
        results = run_set(cases, tools, surf, args.seed, poses_out=poses_out)
        summary[name] = summarise(cases, results, cases[0].threshold if cases else None)
        summary[name]["seconds"] = time.time() - t0
        line = "  ".join(f"{t}={summary[name]['tools'][t]['success']:.2f}" for t in tools)
        print(f"{name}: {len(cases)} pairs  {line}  ({time.time() - t0:.0f} s)",
              file=sys.stderr, flush=True)
    tput = {}
    if not args.no_throughput and "surfalign" in tools:
        tput = throughput(ligands, options, args.spacing, repeats)
    if poses_out is not None:
        poses_out.close()
    print_table(summary, tools, tput, dude, fragment_screen)
    if args.json:
        record = {
            "date": datetime.datetime.now().astimezone().isoformat(timespec="seconds"),
            "machine": machine(),
            "versions": {**versions(), "rdkit_build": rdBase.rdkitVersion},
            "parameters": {"seed": args.seed, "resample": args.resample,
                           "quick": args.quick, "pairs": n_pairs,
                           "repeats": repeats, "spacing": args.spacing,
                           "surfalign_options": effective, "same_site_angstrom": SAME_SITE,
                           "fep_series": list(FEP_SERIES),
                           "rdshapealign_color": {"useColors": True, "opt_param": 0.5},
                           "rdshapealign_shape": {"useColors": False, "opt_param": 1.0}},
            "sets": summary,
            "dude": dude,
            "fragment_screen": fragment_screen,
            "dude_parameters": {"decoys": args.decoys, "ligands": n_ligands,
                                "fragments": n_fragments},
            "throughput_pairs_per_second": tput,
            "seconds": time.time() - t_start,
        }
        write_json(args.json, record)
        print(f"\nwritten: {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
