"""Conformer ensembles: which records are conformers of one molecule, and how surfalign
makes K conformers of a molecule. One rule each, used by `surfalign prepare`,
`surfalign screen` (library and query) and `surfalign.screen()`.

Grouping: consecutive records of one file with the same name are conformers of one
molecule (as OMEGA writes them and ROCS reads them); a molecule is scored by its best
conformer (the records may also be its protonation states or tautomers, as DUD-E
writes them). A record named as the one before it but of another constitution (heavy-atom
formula, how its heavy atoms are bonded, or its number of π bonds: chem.heavy_skeleton)
is a molecule of its own: two compounds that share a name (a series numbered "1", "1",
..., isomers all "Untitled", naphthalene and tetralin) are not one molecule, and taking
them for one would drop all but one from a screen. Stereoisomers share a constitution,
as a molecule's protonation states and tautomers do, and stay one molecule.

Generation: K conformers from RDKit's ETKDG (version 3) with a fixed seed, so the same
molecule always gives the same ensemble, and RMSD pruning (heavy atoms, after optimal
superposition): two conformers closer than PRUNE_RMSD are one, so a rigid molecule has
fewer than K. A library molecule's conformers replace the record's own coordinates (a
query's are added to its own: generated_beside); they keep ETKDG's geometry: relaxing them with a force field (minimize=True, chem.minimize_conformers, as
OMEGA relaxes its conformers) lowered surfalign's enrichment on DUD-E fabp4 instead of
raising it (scripts/bench_conformers.py; README, "Benchmarks", screening), so it is an
option for experiments, not the rule of `--conformers`. One molecule's embedding is
bounded in time; a molecule that reaches the bound (chem.EMBED_TIMEOUT says why it
then has no conformer of ETKDG's) or that ETKDG cannot embed at all is kept as its
record, the coordinates it was read with, as without K: with a note saying so
(generation_notes), not lost from the screen. A record of several fragments (a 3D salt)
has the conformers of its largest, as a SMILES record is embedded (chem.largest_fragment),
with a note naming what was left out.

    from surfalign.conformers import conformer_groups, generate_conformers
    for group in conformer_groups(surfalign.read_molecules("library.sdf")):
        ...                      # group.molecules: its conformers, group.errors
    ensemble = generate_conformers(molecule, 10)   # list of Molecule, one per conformer
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Iterable, Iterator, List, Optional

import numpy as np

from . import chem
from .chem import (EMBED_SEED, InputError, Molecule, RecordError, SkippedRecord,
                   drop_added_hydrogens, embed_conformers, heavy_formula, heavy_skeleton,
                   minimize_conformers, rdkit_messages, record_where)

# What --conformers K does with a molecule ETKDG builds no conformer for (generate_conformers),
# in the words of every command's help.
NO_CONFORMER_HELP = (f"a molecule ETKDG cannot embed, or not within {chem.EMBED_TIMEOUT:g} s, "
                     "keeps its own coordinates, with a note")

# Conformers asked of one molecule at most (K of --conformers, generate_conformers' k):
# ETKDG holds all K in memory until its call ends (10**8 of ethanol is a MemoryError;
# past RDKit's unsigned int count, an OverflowError) and stops at chem.EMBED_TIMEOUT,
# within which no drug-sized molecule embeds this many: a larger K only ends in none.
MAX_CONFORMERS = 10_000

# Å, heavy-atom RMSD below which two generated conformers count as one (ETKDG's
# pruneRmsThresh; 0.5 Å is the usual choice of conformer generators for shape screens:
# closer conformers overlay to within the 2 Å spacing of the surface points anyway).
PRUNE_RMSD = 0.5


@dataclass
class ConformerGroup:
    """One molecule of a library: its conformers (records or generated), in order, and
    the errors of records of it that could not be read."""

    name: str
    source: str
    index: int                  # 0-based record index of its first record
    molecules: List[Molecule] = field(default_factory=list)
    errors: List[RecordError] = field(default_factory=list)
    skipped: int = 0            # its records read_molecules passed over (SkippedRecord)
    # (chem.heavy_formula, chem.heavy_skeleton) of its first record read
    formula: Optional[tuple] = None

    @property
    def n_records(self) -> int:
        return len(self.molecules) + len(self.errors) + self.skipped


class OpenGroup:
    """The molecule conformer_groups has open, for a reader that asks, before it builds
    its next record, whether that record continues it (a resumed `prepare` passes over
    the records of a molecule its library holds: with --conformers K only the first is
    stored under its own index)."""

    def __init__(self):
        self.group: Optional[ConformerGroup] = None
        self.next_index: Optional[int] = None   # of the record after the group's last

    def continued_by(self, record) -> Optional[ConformerGroup]:
        """The open group, if record (as read_molecules would yield it) joins it by
        conformer_groups' rule and comes right after the group's last record; None
        otherwise (also when the group is not the one read just before: a reader that
        reads ahead)."""
        group = self.group
        if group is None or record.index is None or record.index != self.next_index:
            return None
        return group if _joins(group, record) else None


def conformer_groups(records: Iterable,
                     open_group: Optional[OpenGroup] = None) -> Iterator[ConformerGroup]:
    """Groups a stream of Molecule / RecordError / SkippedRecord (read_molecules of one
    or several files) into molecules: consecutive records of one source with the same
    name. A record that failed with the group's name stays in the group (its other
    conformers are still used), as does a skipped one (counted); a file-level error
    (index None) is a group of its own with no molecule. open_group: kept up to date
    with the group being filled, after each record."""
    group = None
    for record in records:
        if not isinstance(record, (Molecule, RecordError, SkippedRecord)):
            raise TypeError(f"conformer_groups groups the records of read_molecules "
                            f"(Molecule, RecordError or SkippedRecord), not a "
                            f"{type(record).__name__}")
        if group is None or not _joins(group, record):
            if group is not None:
                yield group
            index = record.index if record.index is not None else -1
            group = ConformerGroup(name=_name(record), source=record.source, index=index)
        if group.formula is None:
            group.formula = _formula(record)
        if isinstance(record, RecordError):
            group.errors.append(record)
        elif isinstance(record, SkippedRecord):
            group.skipped += 1
        else:
            group.molecules.append(record)
        if open_group is not None:
            open_group.group = group
            open_group.next_index = None if record.index is None else record.index + 1
    if group is not None:
        yield group


def _name(record) -> str:
    return record.name if record.name is not None else ""


def _joins(group: ConformerGroup, record) -> bool:
    """record is a conformer of group's molecule: the same source and name, and a
    formula that fits (_same_structure); a file-level error joins none."""
    return record.source == group.source and _name(record) == group.name \
        and record.index is not None and _same_structure(group, record)


def _formula(record) -> Optional[tuple]:
    """(chem.heavy_formula, chem.heavy_skeleton) of a Molecule or SkippedRecord; None
    for a RecordError."""
    if isinstance(record, SkippedRecord):
        return record.formula, record.skeleton
    if isinstance(record, Molecule):
        return heavy_formula(record.elements), heavy_skeleton(record.mol)
    return None


def _same_structure(group: ConformerGroup, record) -> bool:
    """record (a Molecule, RecordError or SkippedRecord) can be a conformer of group's
    molecule, whose constitution is that of its first record read or skipped: the same
    heavy-atom formula and, where both have bonds, the same skeleton. A record that
    failed to read keeps its name's group, as it cannot be compared."""
    mine, theirs = _formula(record), group.formula
    if mine is None or theirs is None:
        return True
    (formula, skeleton), (group_formula, group_skeleton) = mine, theirs
    if formula != group_formula:
        return False
    if skeleton is None or group_skeleton is None:
        return True
    (graph, pi), (group_graph, group_pi) = skeleton, group_skeleton
    return graph == group_graph and (pi is None or group_pi is None or pi == group_pi)


def generate_conformers(molecule: Molecule, k: int, *, seed: int = EMBED_SEED,
                        prune_rmsd: float = PRUNE_RMSD, threads: int = 1,
                        minimize: bool = False) -> List[Molecule]:
    """Up to k conformers of a molecule read from an RDKit format (seeded ETKDGv3,
    RMSD-pruned, see the module's text), each a Molecule with the record's name, source
    and index. Hydrogens the molecule does not have are used for the geometry and
    removed again. minimize: relax them with chem.minimize_conformers and prune again
    (two can relax into one minimum); a molecule without MMFF94 parameters gets UFF,
    or no relaxation, and a warning on each conformer saying so. When ETKDG builds none
    (it cannot embed the molecule, or reached chem.EMBED_TIMEOUT) the molecule itself
    is the one conformer, as it is without k, with a warning saying so. A molecule of
    several fragments (a salt) has the conformers of its largest, each with a warning
    naming what was left out (ETKDG would pile the fragments on one another). Raises
    InputError when the molecule has no bonds to embed (PQR, XYZR). threads: RDKit
    embeds (and relaxes) the conformers on that many threads; they are the same for any
    number. molecule may also be an RDKit Mol (read by Molecule.from_rdkit; one without
    a conformer, as from a SMILES, is embedded) or a PreparedMolecule (its molecule)."""
    from rdkit import Chem
    from .align import molecule_of, not_a_molecule, whole_number
    k = whole_number("k", k, 1, MAX_CONFORMERS)
    molecule = molecule_of(molecule)
    if chem.is_rdkit_mol(molecule):
        molecule = Molecule.from_rdkit(molecule, embed=True)
    elif not isinstance(molecule, Molecule):
        raise not_a_molecule(molecule)
    if molecule.mol is None:
        raise InputError(RecordError(molecule.source, molecule.index, molecule.name,
                                     "conformers need bonds: give the molecule as SDF, "
                                     "MOL2 or SMILES, not PQR or XYZR"))
    mol, stripped = chem.largest_fragment(Chem.Mol(molecule.mol))
    n = mol.GetNumAtoms()
    molh = Chem.AddHs(mol, addCoords=True)
    with rdkit_messages() as log:
        ids, timed_out = embed_conformers(molh, k, log, seed=seed, prune_rmsd=prune_rmsd,
                                           threads=threads)
    if not ids:
        why = (f"ETKDG reached its {chem.EMBED_TIMEOUT:g} s bound, and RDKit keeps none "
               "of the conformers of a call it stops") if timed_out else \
            f"ETKDG failed ({log.first('embedding failed')})"
        note = f"none of {k} conformers generated: {why}{_KEPT_AS_READ}"
        return [replace(molecule, warnings=molecule.warnings + (note,))]
    warnings = (stripped,) if stripped else ()
    if minimize:
        with rdkit_messages():
            field = minimize_conformers(molh, threads)
        if field == "UFF":
            warnings = ("no MMFF94 parameters: conformers relaxed with UFF",)
        elif field == "none":
            warnings = ("no force-field parameters: conformers not relaxed",)
        ids = _pruned(molh, ids, prune_rmsd)
    molh = drop_added_hydrogens(molh, n)
    out = []
    for cid in ids:
        one = Chem.Mol(molh, False, cid)
        conformer = Molecule.from_rdkit(one, molecule.name, add_hs=False)
        conformer.source, conformer.index = molecule.source, molecule.index
        conformer.embedded = True
        conformer.warnings = conformer.warnings + warnings
        out.append(conformer)
    return out


# How generate_conformers' note on a molecule ETKDG built none for ends (none_generated).
_KEPT_AS_READ = "; the coordinates as read are its one conformer"


def none_generated(conformers: List[Molecule]) -> Optional[str]:
    """generate_conformers' note when ETKDG built no conformer and the molecule as read
    is the one returned; None when the conformers are ETKDG's."""
    if len(conformers) == 1 and conformers[0].warnings and \
            conformers[0].warnings[-1].endswith(_KEPT_AS_READ):
        return conformers[0].warnings[-1]
    return None


def generation_notes(record: Molecule, conformers: List[Molecule]) -> List[str]:
    """What generating `conformers` from `record` has to say: one "where: note" line per
    warning they carry that the record does not (its own were said when it was read),
    each once however many conformers carry it."""
    said = set(record.warnings)
    notes = dict.fromkeys(w for m in conformers for w in m.warnings if w not in said)
    where = record_where(record.source, record.index, record.name)
    return [f"{where}: {note}" for note in notes]


def _pruned(molh, ids: List[int], threshold: float) -> List[int]:
    """The conformers, in order, without those within `threshold` Å heavy-atom RMSD of
    one kept before them, after optimal superposition and over the molecule's
    symmetries (as ETKDG's own pruning measures it)."""
    from rdkit import Chem
    from rdkit.Chem import rdMolAlign
    if threshold <= 0 or len(ids) < 2:
        return list(ids)
    heavy = {cid: Chem.RemoveHs(Chem.Mol(molh, False, cid), sanitize=False) for cid in ids}
    kept: List[int] = []
    for cid in ids:
        if all(rdMolAlign.GetBestRMS(heavy[cid], heavy[j]) >= threshold for j in kept):
            kept.append(cid)
    return kept


def generated_beside(records: list, conformers: List[Molecule],
                     prune_rmsd: float = PRUNE_RMSD) -> List[Molecule]:
    """The generated `conformers` that are new beside a molecule's own `records`
    (Molecule or PreparedMolecule): those within prune_rmsd Å heavy-atom RMSD of a
    record (after optimal superposition, as _pruned measures) are that record, and
    left out. A query keeps its own conformers and gains these: its record is often
    the bioactive (crystal) conformation, which no generated conformer should replace."""
    from rdkit import Chem
    from rdkit.Chem import rdMolAlign
    from .align import molecule_of
    own = [molecule_of(r).mol for r in records]
    if prune_rmsd <= 0 or any(m is None for m in own):
        return list(conformers)
    own = [Chem.RemoveHs(m, sanitize=False) for m in own]
    kept = []
    for conformer in conformers:
        heavy = Chem.RemoveHs(conformer.mol, sanitize=False)
        if all(m.GetNumAtoms() != heavy.GetNumAtoms()
               or rdMolAlign.GetBestRMS(heavy, m) >= prune_rmsd for m in own):
            kept.append(conformer)
    return kept


def placement(conformer: Molecule, onto: Molecule) -> np.ndarray:
    """The rigid transform (4, 4) that superposes `conformer` onto `onto` (the record it
    was generated from) by their heavy atoms (Kabsch). ETKDG builds a conformer about
    the origin: a query conformer's hits are moved by it into the query record's frame,
    the conformer itself (and so every score) left as generated."""
    from . import _engine
    heavy = [i for i, e in enumerate(onto.elements) if e != "H"] or list(range(onto.n_atoms))
    return np.asarray(_engine.kabsch(np.ascontiguousarray(onto.xyz[heavy]),
                                     np.ascontiguousarray(conformer.xyz[heavy])))


def generated(record: Molecule, k: int, threads: int = 1) -> tuple:
    """(conformers, notes): k conformers generated from `record` (generate_conformers,
    on `threads` threads) and what generating them has to say (generation_notes). The
    one place notes are made: only conformers generated here have any to say."""
    conformers = generate_conformers(record, k, threads=threads)
    return conformers, generation_notes(record, conformers)


def ensemble(group: ConformerGroup, k: int = 0, threads: int = 1) -> tuple:
    """(conformers, notes) of a molecule: the conformers it is scored by, its records'
    (k = 0; no notes) or k generated from its first record (generated)."""
    if k <= 0 or not group.molecules:
        return list(group.molecules), []
    return generated(group.molecules[0], k, threads)


__all__ = ["PRUNE_RMSD", "ConformerGroup", "conformer_groups", "ensemble",
           "generate_conformers", "generated", "generated_beside", "generation_notes",
           "none_generated", "placement"]
