"""Screening: every molecule of a library aligned onto a query and ranked.

    import surfalign
    result = surfalign.screen("crystal_ligand.mol2", "library.sdf.gz", top=100)
    for hit in result.hits[:10]:
        print(hit.rank, hit.name, hit.similarity, hit.conformer)
    mol = result.hits[0].mol()          # the best pose, an RDKit Mol on the query

A library molecule is scored by its best alignment over its conformers (consecutive
records with the same name, or K generated ones: `surfalign.conformers`) and over the
query's conformers, by the final score `similarity` (the weighted mean of its surface,
volume and colour terms, see surfalign/alignment.hpp and `surfalign align --help`; ties
keep the library's order), or by its probe-weighted form `tversky` with the matching
option rank_by_tversky (a fragment library against a larger query). The library is
read and worked on a chunk of molecules at a time, so it is never in memory as a
whole: locally each chunk's
conformers are prepared and aligned on `threads` cores at once (the engine releases the
GIL; the next chunk is read and prepared while the one before is aligned), on a Dask
cluster (`scheduler=`) each chunk is a task that a worker prepares and
aligns. Only the scores of every molecule and the poses of the best `top` are kept.
"""

from __future__ import annotations

import contextlib
import heapq
import itertools
import os
import time
import uuid
from dataclasses import dataclass, field, fields as dataclass_fields, replace
from typing import Callable, Iterator, List, Optional

import numpy as np

from .chem import (DEFAULT_MAX_ATOMS, RDKIT_SOURCE, InputError, Molecule, RecordError, counted,
                   is_rdkit_mol, molfile_with_fallback, one_line, rdkit_messages,
                   read_molecules, record_where)
from .files import refuse_repeated
from .library import DEFAULT_CHUNK
from .conformers import (MAX_CONFORMERS, ConformerGroup, conformer_groups, ensemble,
                         generated, generated_beside, placement)

# Poses kept (and written to HITS.sdf) by default.
DEFAULT_TOP = 100

# the final scores, similarity's three terms (the shape and chemistry it is made of, as
# ROCS gives ShapeTanimoto and ColorTanimoto), the paper's score and the pose's measures
SCORE_FIELDS = ("similarity", "tversky", "surface_similarity", "volume_similarity",
                "colour_similarity", "score", "rmsd", "surface_rmsd",
                "probe_coverage", "reference_coverage", "n_matched")
CSV_COLUMNS = ("rank", "name", "source", "index", "conformer", "n_conformers",
               "query_conformer", *SCORE_FIELDS, "seconds", "error")


@dataclass
class Hit:
    """One library molecule's result: its best alignment onto the query (over its
    conformers and the query's), or the error that kept it from being scored."""

    order: int                  # 0-based position of the molecule in the library
    name: str
    source: str
    index: int                  # 0-based record index of the molecule's first record
    n_conformers: int = 0       # conformers prepared and aligned
    conformer: int = -1         # the best one's number within the molecule, from 0
    query_conformer: int = -1   # the query conformer it was best on
    similarity: float = 0.0     # the final score (ranks the library, unless ranked_by)
    tversky: float = 0.0
    surface_similarity: float = 0.0     # similarity's terms (surfalign align --help)
    volume_similarity: float = 0.0
    colour_similarity: float = 0.0
    score: float = 0.0          # the paper's score of that pose
    rmsd: float = float("nan")
    surface_rmsd: float = float("nan")
    probe_coverage: float = 0.0
    reference_coverage: float = 0.0
    n_matched: int = 0
    seconds: float = 0.0        # preparation and alignment, summed over its conformers
    n_records: int = 1          # input records it was read from (a .surf molecule: 1)
    error: str = ""             # why it has no score (every conformer failed)
    rank: Optional[int] = None  # 1 = best; None for a molecule that failed
    pose: Optional[str] = field(default=None, repr=False)  # SD record, for the top ones
    # the score field that ranks: "similarity", or "tversky" with rank_by_tversky
    ranked_by: str = field(default="similarity", repr=False)

    @property
    def aligned(self) -> bool:
        return self.conformer >= 0

    def __repr__(self) -> str:
        if not self.aligned:
            return f"Hit(rank={self.rank}, {self.name!r}, error={self.error!r})"
        return (f"Hit(rank={self.rank}, {self.name!r}, similarity={self.similarity:.3f}, "
                f"tversky={self.tversky:.3f}, conformer={self.conformer} of "
                f"{self.n_conformers}, query_conformer={self.query_conformer})")

    def sdf_block(self) -> Optional[str]:
        """The best pose's SD record as `surfalign screen -o HITS.sdf` writes it: its
        scores as SD properties and the screen's own (rank, conformer, query
        conformer); None when no pose is kept (below the top)."""
        if self.pose is None:
            return None
        extra = (f">  <surfalign_screen_rank>\n{self.rank}\n\n"
                 f">  <surfalign_conformer>\n{self.conformer}\n\n"
                 f">  <surfalign_query_conformer>\n{self.query_conformer}\n\n")
        end = self.pose.rstrip().rfind("$$$$")
        return self.pose[:end] + extra + "$$$$\n"

    def mol(self):
        """The best pose as an RDKit Mol in the frame of the query conformer it scored
        best against (query_conformer), with the properties of sdf_block(). None for a
        hit beyond the screen's `top` (only the best `top` poses are kept, so that a
        library's poses are never all in memory: screen again with a larger top for
        more) and for a molecule that failed. None rather than an error: a loop over
        result.hits tells the two kinds of hit apart by it."""
        block = self.sdf_block()
        if block is None:
            return None
        import io
        from rdkit import Chem
        return molfile_with_fallback(lambda sanitize: next(iter(Chem.ForwardSDMolSupplier(
            io.BytesIO(block.encode()), sanitize=sanitize, removeHs=False)), None))[0]

    @property
    def rank_score(self) -> float:
        """The score the library is ranked by (similarity, or tversky)."""
        return getattr(self, self.ranked_by)

    def sort_key(self) -> tuple:
        return (-self.rank_score, self.order)

    def csv_row(self) -> list:
        def number(v, digits):
            return "" if v is None or (isinstance(v, float) and not np.isfinite(v)) \
                else f"{v:.{digits}f}"
        scored = self.aligned
        return ["" if self.rank is None else self.rank, self.name, self.source, self.index,
                self.conformer if scored else "", self.n_conformers,
                self.query_conformer if scored else "",
                *(number(getattr(self, f), 6) if scored and f != "n_matched" else
                  (self.n_matched if scored else "") for f in SCORE_FIELDS),
                f"{self.seconds:.4f}", self.error]

    def to_dict(self) -> dict:
        """The hit's fields as plain JSON values (NaN is None). A molecule that failed
        has None for every field that only an alignment gives (its conformers and
        scores), as SCORES.csv leaves them blank: a table of them must not read a
        failure as a score of 0."""
        from .files import json_safe
        out = {f.name: getattr(self, f.name) for f in dataclass_fields(self)
               if f.name not in ("pose", "n_records", "ranked_by")}
        if not self.aligned:
            out.update(dict.fromkeys(("conformer", "query_conformer", *SCORE_FIELDS)))
        return json_safe(out)


@dataclass
class ScreenResult:
    """The ranked hits (best first; molecules that failed at the end, unranked), the
    records that could not be read or prepared, and the query's conformers."""

    hits: List[Hit]
    errors: List[RecordError]
    query_name: str
    n_query_conformers: int
    seconds: float = 0.0
    complete: bool = True       # False: interrupted, the hits are those done
    # "where: note" lines on generated conformers, the query's first (a molecule ETKDG
    # built none for is kept as read: conformers.generation_notes)
    notes: List[str] = field(default_factory=list)

    def __len__(self) -> int:
        return len(self.hits)

    def __repr__(self) -> str:      # the best few, not every hit of a large library
        best = ", ".join(f"{h.name!r} {h.rank_score:.3f}" for h in self.top(3))
        more = ", ..." if len(self.top(4)) > 3 else ""
        # the failed molecules are hits too (unranked rows of the scores): counted apart
        ranked = sum(h.rank is not None for h in self.hits)
        failed = len(self.hits) - ranked
        return (f"ScreenResult(query {self.query_name!r}, {counted(ranked, 'molecule')} "
                f"ranked{f', {failed} failed' if failed else ''}, "
                f"{counted(len(self.errors), 'error')}{'' if self.complete else ', interrupted'}"
                f"{': ' + best + more if best else ''})")

    def __iter__(self):
        return iter(self.hits)

    def top(self, n: int) -> List[Hit]:
        return [h for h in self.hits if h.rank is not None][:n]

    def to_pandas(self):
        """A DataFrame of the hits, SCORES.csv's columns (surfalign.tables.to_pandas)."""
        from .tables import to_pandas
        return to_pandas(self)


@dataclass
class _Settings:
    """What a chunk needs besides its molecules (sent once per task)."""

    key: str                    # names the query's aligners in a worker's cache
    prepare: dict               # preparation options
    matching: dict              # the engine's matching options
    conformers: int             # K generated per library molecule; 0: the records'
    threads: int
    top: int                    # poses kept per chunk (the best overall are among them)
    query_name: str
    parameters: dict            # the library's preparation options (for .surf rows)
    # per query conformer generated (--query-conformers), the transform (4, 4 nested
    # lists) into the query record's frame, where its hits are placed; () otherwise
    query_frames: tuple = ()


@dataclass
class _Item:
    """One library molecule in a chunk: a ConformerGroup (to prepare) or the rows of
    a prepared library (LibraryRow list)."""

    order: int
    group: Optional[ConformerGroup] = None
    rows: Optional[list] = None

    @property
    def name(self):
        return self.group.name if self.group is not None else self.rows[0].name

    @property
    def source(self):
        return self.group.source if self.group is not None else self.rows[0].source

    @property
    def index(self):
        return self.group.index if self.group is not None else self.rows[0].molecule

    def where(self) -> str:
        """Its first record, as every message names a record."""
        first = self.group if self.group is not None else self.rows[0]
        return record_where(first.source, first.index, first.name)


@dataclass
class ChunkResult:
    hits: List[Hit]
    errors: List[RecordError]
    n_conformers: int
    seconds: float              # wall time of the chunk
    seconds_align: float = 0.0  # of it, aligning (engine calls, `threads` at once)
    # "where: note" lines on generated conformers (conformers.generation_notes)
    notes: List[str] = field(default_factory=list)
    # the library's read errors said while this chunk's molecules were read (Screen.run
    # gives them here, not with the chunk before, which on several threads or a cluster
    # is still being aligned when the next one is read)
    read_errors: List[RecordError] = field(default_factory=list)


@dataclass
class _Query:
    """The query's prepared conformers as one object (Dask scatters a list item by
    item)."""

    conformers: list


# Per process: the query's engine Aligners by settings key (a Dask worker keeps them
# between the tasks of one screen).
_ALIGNERS: dict = {}


def _aligners(query: list, settings: _Settings) -> list:
    from . import _engine
    aligners = _ALIGNERS.get(settings.key)
    if aligners is None:
        if len(_ALIGNERS) > 4:
            _ALIGNERS.clear()
        # a screen's query meets the whole library: its SES cells are set up once
        aligners = [_engine.Aligner(q.descriptor(), many_probes=True, **settings.matching)
                    for q in query]
        _ALIGNERS[settings.key] = aligners
    return aligners


@dataclass
class _Staged:
    """A chunk read and prepared, ready to align: its hits, the errors and notes said so
    far and its units (hit, conformer number, descriptor holder, pose maker)."""

    hits: List[Hit]
    errors: List[RecordError]
    notes: List[str]            # on generated conformers (conformers.generation_notes)
    units: list
    t_start: float

    def pairs(self, n_query: int) -> list:
        return [(u, q) for u in self.units for q in range(n_query)]


def _stage(items: List[_Item], settings: _Settings, threads: int) -> _Staged:
    """Reads (a .surf's rows) or prepares (a molecule's conformers, `threads` at once)
    every conformer of a chunk; a bad record becomes its hit's error."""
    from .align import prepare_many
    t_start = time.perf_counter()
    ranked_by = rank_field(settings.matching)
    hits, errors, notes = [], [], []
    units = []                  # (hit, conformer number, descriptor holder, pose maker)
    for item in items:
        hit = Hit(order=item.order, name=item.name, source=item.source, index=item.index,
                  n_records=item.group.n_records if item.group is not None else 1,
                  ranked_by=ranked_by)
        hits.append(hit)
        if item.rows is not None:
            for row in item.rows:
                try:
                    units.append((hit, row.conformer, row.surface(), row))
                except ValueError as e:     # a damaged row: the others are still screened
                    error = row.damaged(e)
                    errors.append(error)
                    hit.error = hit.error or error.message
            continue
        try:           # the group's read errors were said when it was read
            with rdkit_messages():
                conformers, conformer_notes = ensemble(item.group, settings.conformers, threads)
        except (InputError, ValueError, RuntimeError) as e:
            errors.append(RecordError.of(e, item.source, item.index, item.name))
            hit.error = one_line(e)
            continue
        notes.extend(conformer_notes)
        # a PreparedMolecule given in the library is its own pose maker; a Molecule's
        # is the PreparedMolecule made of it below
        units.extend((hit, k, molecule, None if isinstance(molecule, Molecule) else molecule)
                     for k, molecule in enumerate(conformers))
        if not conformers and not hit.error:
            hit.error = one_line(item.group.errors[0].message) if item.group.errors \
                else "no conformer"
    # prepare what is not prepared yet, a chunk at once on `threads` cores
    todo = [u for u in units if isinstance(u[2], Molecule)]
    if todo:
        with rdkit_messages():
            prepared = prepare_many([u[2] for u in todo], threads=threads,
                                    keep_surface=False, **settings.prepare)
        ready = {}
        for (hit, k, molecule, _), p in zip(todo, prepared):
            if isinstance(p, Exception):
                errors.append(RecordError(molecule.source, molecule.index, molecule.name,
                                          f"conformer {k}: {one_line(p)}"))
                hit.error = hit.error or one_line(p)
            else:
                ready[(id(hit), k)] = p
                hit.seconds += sum(p.seconds.values())
        units = [(h, k, ready[(id(h), k)], ready[(id(h), k)]) if isinstance(s, Molecule)
                 else (h, k, s, m) for h, k, s, m in units
                 if not isinstance(s, Molecule) or (id(h), k) in ready]
    return _Staged(hits=hits, errors=errors, notes=notes, units=units, t_start=t_start)


def _align_pair(aligners: list, pair) -> tuple:
    """(the engine's poses or the error, start and end on the clock) of one conformer
    onto one query conformer."""
    (hit, k, surface, _), q = pair
    t0 = time.perf_counter()
    try:
        result = aligners[q].align(_descriptor(surface))
    except (ValueError, RuntimeError) as e:
        result = e
    return result, t0, time.perf_counter()


def _finish(staged: _Staged, pairs: list, outcomes: list, query: list,
            settings: _Settings, pose_above: float) -> ChunkResult:
    """Each hit's best alignment over its conformers and the query's, and the poses of
    the chunk's best `settings.top` whose rank score is above pose_above."""
    hits, errors = staged.hits, staged.errors
    ranked_by = rank_field(settings.matching)
    best = {}                   # id(hit) -> (rank score, unit, query, result dict)
    counted = set()
    failed = {}                 # id(hit) -> its first alignment error
    for ((hit, k, surface, maker), q), (result, t0, t1) in zip(pairs, outcomes):
        hit.seconds += t1 - t0
        if isinstance(result, Exception):
            errors.append(RecordError(hit.source, hit.index, hit.name,
                                      f"conformer {k}: {one_line(result)}"))
            failed.setdefault(id(hit), f"conformer {k}: {one_line(result)}")
            continue
        if (id(hit), k) not in counted:      # conformers aligned, failures not counted
            counted.add((id(hit), k))
            hit.n_conformers += 1
        if not result:
            continue
        r = result[0]
        s = float(r.get(ranked_by, 0.0))
        old = best.get(id(hit))
        if old is None or s > old[0]:       # ties: the first conformer, query conformer
            best[id(hit)] = (s, (hit, k, surface, maker), q, r)
    for hit in hits:
        if id(hit) in best:
            _, (_, k, _, _), q, r = best[id(hit)]
            hit.conformer, hit.query_conformer = k, q
            for f in SCORE_FIELDS:
                setattr(hit, f, type(getattr(hit, f))(r.get(f, getattr(hit, f))))
            hit.error = ""
        elif not hit.error and not hit.n_conformers:
            # every alignment failed, or no conformer could be prepared: not ranked (an
            # aligned molecule that matched nothing keeps similarity 0 and is ranked)
            hit.error = failed.get(id(hit), "no conformer could be prepared")
    # the poses of the chunk's best: the best `top` of the whole screen are among them
    for hit in heapq.nsmallest(settings.top, [h for h in hits if id(h) in best
                                              and h.rank_score > pose_above],
                               key=Hit.sort_key):
        _, (_, k, surface, maker), q, r = best[id(hit)]
        try:
            hit.pose = _pose_block(r, query[q], maker, settings, q)
        except (ValueError, RuntimeError) as e:     # an InputError's message, not its place twice
            reason = RecordError.of(e, hit.source, hit.index, hit.name).message
            errors.append(RecordError(hit.source, hit.index, hit.name,
                                      f"cannot write its pose: {reason}"))
    aligning = (max(o[2] for o in outcomes) - min(o[1] for o in outcomes)) if outcomes else 0.0
    return ChunkResult(hits=hits, errors=errors, notes=staged.notes,
                       n_conformers=len(staged.units),
                       seconds=time.perf_counter() - staged.t_start, seconds_align=aligning)


def screen_chunk(query: list, items: List[_Item], settings: _Settings,
                 pose_above: float = -1.0) -> ChunkResult:
    """Prepares (or reads) and aligns one chunk of library molecules onto the query's
    conformers; the unit of work of a Dask task. Poses are written for the chunk's best
    `settings.top` whose rank score is above pose_above (the screen's top so far: a
    molecule below it cannot be among the poses kept)."""
    if isinstance(query, _Query):
        query = query.conformers
    with contextlib.closing(_local_chunks(query, [items], settings,
                                          lambda: pose_above)) as results:
        return next(results)


def _local_chunks(query: list, chunks, settings: _Settings,
                  pose_above: Callable) -> Iterator[ChunkResult]:
    """Each chunk prepared (or read) and aligned in turn, on `settings.threads` cores;
    pose_above() is the screen's top as it stands after the chunks before. On several
    threads there is no pause between chunks: the next chunk is read and prepared, and
    its alignments queued, while the pool still aligns the one before, whose result is
    then finished. Reading, decoding and ranking hold the GIL; aligning does not, so
    they overlap, and no core waits at a chunk's end for the last alignment of it."""
    from concurrent.futures import ThreadPoolExecutor
    from .align import thread_count
    threads = thread_count(settings.threads)
    aligners = _aligners(query, settings)
    if threads == 1:
        for items in chunks:
            staged = _stage(items, settings, threads)
            pairs = staged.pairs(len(aligners))
            yield _finish(staged, pairs, [_align_pair(aligners, p) for p in pairs], query,
                          settings, pose_above())
        return
    pool = ThreadPoolExecutor(max_workers=threads)
    chunks = iter(chunks)
    pending = None              # (staged, pairs, futures) of the chunk being aligned
    try:
        while True:
            try:
                items = next(chunks, None)
                staged = None if items is None else _stage(items, settings, threads)
            except BaseException:
                # reading or preparing the next chunk failed or was interrupted (a
                # damaged file, Ctrl-C): the chunk being aligned is finished and given
                # first, as it would have been without the overlap
                if pending is not None:
                    yield _finish_pending(pending, query, settings, pose_above())
                raise
            if staged is None:
                break
            pairs = staged.pairs(len(aligners))
            futures = [pool.submit(_align_pair, aligners, p) for p in pairs]
            if pending is not None:
                yield _finish_pending(pending, query, settings, pose_above())
            pending = (staged, pairs, futures)
        if pending is not None:
            yield _finish_pending(pending, query, settings, pose_above())
    finally:
        # stopped (Ctrl-C, or the caller closed the generator): the queued alignments
        # are dropped and only those running finish
        pool.shutdown(wait=True, cancel_futures=True)


def _finish_pending(pending: tuple, query: list, settings: _Settings,
                    pose_above: float) -> ChunkResult:
    staged, pairs, futures = pending
    return _finish(staged, pairs, [f.result() for f in futures], query, settings,
                   pose_above)


def rank_field(matching: dict) -> str:
    """The score field that ranks poses and library molecules under these matching
    options: the engine's rank_by_tversky (surfalign/alignment.hpp) decides."""
    from .align import align_defaults
    return "tversky" if matching.get("rank_by_tversky", align_defaults()["rank_by_tversky"]) \
        else "similarity"


def _descriptor(surface):
    return surface.descriptor() if callable(getattr(surface, "descriptor", None)) \
        else surface.descriptor


def _pose_block(result: dict, query, maker, settings: _Settings, q: int = 0) -> str:
    """The SD record of the best pose, with the scores as SD properties
    (views.sdf_block); Hit.sdf_block adds the screen's own."""
    from .align import _alignments
    from .views import sdf_block
    from .library import LibraryRow
    probe = maker.prepared(settings.parameters) if isinstance(maker, LibraryRow) else maker
    if settings.query_frames:           # a generated query conformer: into the record's frame
        result = {**result, "transform": np.asarray(settings.query_frames[q])
                  @ np.asarray(result["transform"])}
    alignment = _alignments([result], query, probe)[0]
    return sdf_block(alignment, settings.query_name)


# --------------------------------------------------------------------------- the query

def query_conformers(query, conformers: int = 0, *, add_hs: bool = True,
                     embed: bool = False, max_atoms: Optional[int] = None,
                     read=read_molecules) -> tuple:
    """(name, [Molecule or PreparedMolecule, ...]) of a query: a file (its first
    molecule: its first record and the records after it with the same name; read as
    read_molecules reads it), a Molecule, an RDKit Mol (every conformer), a
    PreparedMolecule or a list of these. conformers > 0: that many generated from the
    first (surfalign.conformers) are added after the query's own, each in the frame
    ETKDG built it in (Screen places their hits in the first's: conformers.placement);
    one within PRUNE_RMSD of an own conformer is that conformer (generated_beside)."""
    from .align import PreparedMolecule, molecule_of
    if isinstance(query, (str, os.PathLike)):
        groups = conformer_groups(read(query, add_hs=add_hs, embed=embed,
                                       max_atoms=max_atoms))
        group = next(groups, None)
        groups.close()
        if group is None or not group.molecules:
            error = group.errors[0] if group and group.errors else \
                RecordError(os.fspath(query), None, None, "no molecule in the file")
            raise InputError(error)
        name, molecules = group.name, list(group.molecules)
    elif isinstance(query, (list, tuple)):
        molecules = [m for q in query for m in query_conformers(
            q, add_hs=add_hs, embed=embed, max_atoms=max_atoms, read=read)[1]]
        if not molecules:
            raise ValueError("the query is an empty list")
        name = _name_of(molecules[0])
    else:
        molecules = _rdkit_conformers(query) if is_rdkit_mol(query) else [query]
        if not isinstance(molecules[0], (Molecule, PreparedMolecule)):
            raise TypeError(f"a query is a file, Molecule, RDKit Mol or PreparedMolecule, "
                            f"not {type(query).__name__}")
        name = _name_of(molecules[0])
    if conformers > 0:
        molecules = _with_generated(molecules, conformers)[0]
    return name, molecules


def _with_generated(records: list, k: int) -> tuple:
    """(the query's own conformers `records` and k generated from its first beside
    them, the generated ones, what generating them has to say, that first): the one
    rule of a query's conformers, for query_conformers and the screen's query."""
    first = _one_fragment(records[0])
    extra, notes = generated(first, k)
    extra = generated_beside(records, extra)
    return list(records) + extra, extra, notes, first


def _one_fragment(query) -> Molecule:
    """The query's first conformer to generate more from: one fragment, as the
    generated ones must be superposed onto it atom for atom (conformers.placement)."""
    from rdkit import Chem
    from .align import molecule_of
    first = molecule_of(query)
    if first.mol is not None and len(Chem.GetMolFrags(first.mol)) > 1:
        raise InputError(RecordError(first.source, first.index, first.name,
                                     "the query is of several fragments (a salt, solvent "
                                     "or mixture): strip them to generate its conformers"))
    return first


def _name_of(m) -> str:
    return m.name


def _rdkit_conformers(mol, default_name: Optional[str] = None, index: int = 0) -> list:
    from rdkit import Chem
    name = mol.GetProp("_Name") if mol.HasProp("_Name") else ""
    ids = [c.GetId() for c in mol.GetConformers()] or [-1]
    out = []
    for cid in ids:
        one = Chem.Mol(mol, False, cid) if cid != -1 else Chem.Mol(mol)
        m = Molecule.from_rdkit(one, name or default_name)
        out.append(replace(m, index=index))
    return out


# --------------------------------------------------------------------------- the library

def library_list(library) -> list:
    """A library as a list, taken once: its files, or its molecules (any iterable of
    them: a generator is read here, not again by each look at what it holds; one
    Molecule, RDKit Mol or PreparedMolecule is a library of one; a RecordError, as
    read_molecules yields, is a molecule that failed)."""
    from .align import PreparedMolecule
    if isinstance(library, (str, os.PathLike, Molecule, PreparedMolecule)) or \
            is_rdkit_mol(library):
        return [library]
    what = ("a library is molecule files, .surf libraries or a list of Molecule, RDKit "
            "Mol or PreparedMolecule")
    try:
        library = list(library)
    except TypeError:
        raise TypeError(f"{what}, not {type(library).__name__}") from None
    paths = [isinstance(x, (str, os.PathLike)) for x in library]
    if any(paths) and not all(paths):
        raise TypeError(f"{what}: not files and molecules in one list")
    for i, x in enumerate(library):
        if not (paths[i] or isinstance(x, (Molecule, PreparedMolecule, RecordError))
                or is_rdkit_mol(x)):
            raise TypeError(f"{what}, not a list holding a {type(x).__name__} (item {i})")
    return library


def _library_items(library, *, chunk: int, errors: list, read=read_molecules,
                   stored: Optional[dict] = None, **reading) -> Iterator[List[_Item]]:
    """Chunks of library molecules (lists of _Item), read as they are needed by read
    (read_molecules, or one taking its arguments: reading). stored: filled with the
    errors a .surf library stored when it was prepared (stored_key -> its path)."""
    from .library import DamagedRows, Library, is_library
    order = itertools.count()
    library = library_list(library)
    if not (library and all(isinstance(p, (str, os.PathLike)) for p in library)):
        yield from _chunks(_python_groups(library, errors), chunk, order)
        return
    for path in library:
        if is_library(path):
            with Library(path) as lib:
                # a bad record of a prepared molecule is reported with its chunk, as
                # with its file's; a molecule that could not be prepared is a row of
                # the scores, as when its file is screened (conformer_groups' rule:
                # Library.error_groups)
                of_molecules, failed = lib.error_groups()
                if stored is not None:
                    stored.update((stored_key(e), lib.path) for e in itertools.chain(
                        *of_molecules.values(), *(g.errors for g in failed)))
                for start, stop in lib.molecule_bounds(chunk):
                    try:
                        rows = lib.rows(start, stop)
                    except DamagedRows as e:    # said, and the rows after still screened
                        errors.append(RecordError(lib.path, None, None, e.reason))
                        continue
                    for key in dict.fromkeys((row.source, row.molecule) for row in rows):
                        errors.extend(of_molecules.pop(key, ()))
                    yield _row_items(rows, order)
            # those of molecules whose rows could not be read
            errors.extend(e for group in of_molecules.values() for e in group)
            yield from _chunks(_reported(failed, errors), chunk, order)
        else:
            yield from _chunks(_file_groups(read(path, **reading), errors), chunk, order)


def stored_key(error: RecordError) -> tuple:
    """What tells a library's stored error among a screen's (Screen.is_stored)."""
    # one_line: a failed molecule's row keeps its error on one line (Hit.error)
    return (error.source, error.index, one_line(error.message))


def _file_groups(records, errors: list) -> Iterator[ConformerGroup]:
    """The molecules of a molecule file (consecutive records with one name); every
    read error goes to errors, a group with nothing readable is left out."""
    for group in _reported(conformer_groups(records), errors):
        if group.molecules or any(e.index is not None for e in group.errors):
            yield group


def _reported(groups, errors: list) -> Iterator[ConformerGroup]:
    """groups, each one's errors put in errors as it is taken: with its chunk."""
    for group in groups:
        errors.extend(group.errors)
        yield group


def _python_groups(library: list, errors: list) -> Iterator[ConformerGroup]:
    """Molecules given in Python (a Molecule, a PreparedMolecule, or an RDKit Mol with
    its conformers): each element is one molecule, whatever its name (a list of unnamed
    Mols would otherwise all be "molecule_1" and group as conformers of one); index: its
    place in the list. Records read from a file (read_molecules' Molecules and
    RecordErrors, in a run) are grouped as the file would be (_file_groups), so that
    list(read_molecules(path)) ranks what path ranks, each molecule by its record index."""
    from .align import PreparedMolecule, molecule_of
    run: list = []              # consecutive records of a file, grouped when the run ends
    for i, x in enumerate(library):
        if _of_a_file(x):
            run.append(x)
            continue
        if run:
            yield from _file_groups(run, errors)
            run = []
        if isinstance(x, RecordError):  # a record read_molecules could not read, as it said
            errors.append(x)
            yield ConformerGroup(name=x.name or "", source=x.source, index=i, errors=[x])
            continue
        try:
            if is_rdkit_mol(x):
                members = _rdkit_conformers(x, default_name=f"molecule_{i + 1}", index=i)
            elif isinstance(x, PreparedMolecule):   # aligned as it is: no copy
                members = [x]
            else:
                members = [replace(x, index=i)]
        except InputError as e:     # reported, and a row of the scores as a bad record
            error = replace(e.error, index=i)   # of a file is: Hit.order stays its place
            errors.append(error)
            yield ConformerGroup(name=error.name or "", source=error.source, index=i,
                                 errors=[error])
            continue
        first = molecule_of(members[0])
        yield ConformerGroup(name=first.name, source=first.source, index=i,
                             molecules=members)
    if run:
        yield from _file_groups(run, errors)


def _of_a_file(x) -> bool:
    """x is a record read_molecules read from a file (a Molecule or RecordError with
    its record index), not a molecule made in Python (Molecule.from_rdkit's "<rdkit>")."""
    return isinstance(x, (Molecule, RecordError)) and x.index is not None and \
        x.source != RDKIT_SOURCE


def _chunks(groups, chunk: int, order) -> Iterator[List[_Item]]:
    batch = []
    for group in groups:
        batch.append(_Item(order=next(order), group=group))
        if len(batch) >= chunk:
            yield batch
            batch = []
    if batch:
        yield batch


def _row_items(rows, order) -> List[_Item]:
    items, current = [], []
    for row in rows:
        if current and row.conformer == 0:
            items.append(_Item(order=next(order), rows=current))
            current = []
        current.append(row)
    if current:
        items.append(_Item(order=next(order), rows=current))
    return items


def count_molecules(library) -> Optional[int]:
    """The number of records (or, for a .surf, molecules) a library holds, counted
    without parsing molecules (for the progress line); None when unknown. An RDKit Mol
    of a Python library counts as its conformers, the records Hit.n_records counts."""
    from .chem import count_records
    from .library import Library, is_library
    paths = library_list(library)
    total = 0
    for path in paths:
        if not isinstance(path, (str, os.PathLike)):
            return sum(max(1, x.GetNumConformers()) if is_rdkit_mol(x) else 1 for x in paths)
        if is_library(path):
            with Library(path) as lib:
                total += lib.n_molecules()
        else:
            n = count_records(path)
            if n is None:
                return None
            total += n
    return total


# --------------------------------------------------------------------------- the screen

def _prepared_query(query, k: int, threads: int, prep: dict, read, reading: dict) -> tuple:
    """(name, PreparedMolecule list, frames, notes) of a screen's query: its conformers
    as given and k generated from its first (k > 0; as query_conformers adds them),
    with each one's placement into that record's frame (_Settings.query_frames: the
    own conformers stay where they are; () when none are generated), and what
    generating them has to say (generation_notes). A conformer that cannot be prepared
    is an InputError naming its record."""
    from .align import molecule_of, prepare_many
    name, records = query_conformers_of(query, 0, read=read, **reading)
    molecules, frames, notes = records, (), []
    if k:
        molecules, extra, notes, first = _with_generated(records, k)
        frames = tuple([np.eye(4).tolist()] * len(records)) + \
            tuple(placement(m, first).tolist() for m in extra)
    with rdkit_messages():
        prepared = prepare_many(molecules, threads=threads, **prep)
    for m, p in zip(molecules, prepared):
        if isinstance(p, Exception):
            m = molecule_of(m)
            raise InputError(RecordError.of(p, m.source, m.index, m.name))
    return name, prepared, frames, notes


class Screen:
    """A screen run chunk by chunk: iterate `run()` for the ChunkResults as they finish
    (stop at any time), then `result()` ranks what was done. `surfalign.screen()` does
    both; the command line streams its outputs between them. Its arguments are
    screen()'s, and front_end: whose words a refused library's advice is in
    (chem.FRONT_ENDS; "cli" names `surfalign prepare`, "python" prepare_library)."""

    def __init__(self, query, library, *, top: int = DEFAULT_TOP, conformers: int = 0,
                 query_conformers: int = 0, threads: int = 0,
                 scheduler=None, chunk: int = DEFAULT_CHUNK, add_hs: bool = True,
                 embed: bool = False, max_atoms: Optional[int] = DEFAULT_MAX_ATOMS,
                 read: Optional[Callable] = None, front_end: str = "python", **options):
        from .align import _check_options, _engine_options, _split_options, whole_numbers
        from .library import (Library, is_library, prepare_again, prepared_otherwise,
                              stored_options)
        top, conformers, query_conformers, chunk = whole_numbers(
            top=(top, 0), conformers=(conformers, 0, MAX_CONFORMERS),
            query_conformers=(query_conformers, 0, MAX_CONFORMERS),
            chunk=(chunk, 1)).values()
        prep, matching = _split_options(options)
        prep = stored_options(prep)
        matching = _engine_options(matching, 1)     # a misspelt option: said before any work
        self.library = library = library_list(library)
        self.library_paths = library if all(isinstance(p, (str, os.PathLike))
                                            for p in library) else []
        refuse_repeated(self.library_paths, "each of its molecules would be ranked twice")
        surf = [p for p in self.library_paths if is_library(p)]
        _refuse_prepared_twice(surf, [p for p in self.library_paths if not is_library(p)])
        parameters, prepared_by = {}, None     # prepared_by: the library prep is from
        for path in surf:
            with Library(path) as lib:
                stored = lib.options
            clash = {k: v for k, v in prep.items() if k in stored and stored[k] != v}
            if clash:
                k = sorted(clash)[0]
                if prepared_by is not None:     # not the caller's option: the other file's
                    raise ValueError(f"{path} was prepared with {k}={stored[k]!r}, "
                                     f"{prepared_by} with {k}={clash[k]!r}: screen them "
                                     "apart or prepare one again with the other's options: "
                                     f"{prepare_again(path, parameters, front_end)}")
                # those given over the library's own, which apply to the rest
                raise ValueError(f"{path} was prepared with {k}={stored[k]!r}, not "
                                 f"{clash[k]!r}: screen it with its own options or prepare "
                                 "it again with these: "
                                 f"{prepare_again(path, {**stored, **prep}, front_end)}")
            parameters, prepared_by = stored, path
            prep = stored_options(stored)
        if surf and conformers:
            raise ValueError("conformers apply to molecule files: a .surf library holds "
                             "its conformers (surfalign prepare --conformers K)")
        self.parameters = parameters or _check_options(prep)
        self.reading = {"add_hs": add_hs, "embed": embed, "max_atoms": max_atoms}
        self.read = read or read_molecules      # what reads a file (read_molecules' arguments)
        self.query_name, self.query, frames, self.query_notes = _prepared_query(
            query, query_conformers, threads, prep, self.read, self.reading)
        self.query_notes += _embedded_query_note(self.query, self.query_name,
                                                 query_conformers, front_end)
        self.library_notes = _reading_notes(self.library_paths, self.reading, front_end)
        fingerprint = self.query[0].fingerprint
        for path in surf:
            with Library(path) as lib:
                if lib.fingerprint != fingerprint:
                    raise ValueError(prepared_otherwise(
                        path, lib.fingerprint, fingerprint, "the query's are",
                        self.query[0].parameters, front_end))
                lib.check_states(front_end)
                self.library_notes.extend(_unfinished_notes(lib, front_end))
        self.settings = _Settings(
            key=uuid.uuid4().hex, prepare=prep, matching=matching,
            conformers=conformers, threads=threads, top=top, query_name=self.query_name,
            parameters=self.parameters, query_frames=frames)
        self.top = top
        self.scheduler = scheduler
        self.chunk = chunk
        self.hits: List[Hit] = []
        self.errors: List[RecordError] = []
        self.notes: List[str] = []          # of the library's generated conformers
        self._read_errors: List[RecordError] = []
        # the errors .surf libraries stored when they were prepared (stored_key -> the
        # library): said again by every screen of them, but no failure of this one
        self._stored: dict = {}
        self._chunk_read_errors: dict = {}      # first Hit.order of a chunk -> its read errors
        self._read_errors_given = 0             # _read_errors given with a chunk read so far
        # where reading the library stopped with an exception (the chunk that could not be
        # read, after the last molecule read), for the message that reports it
        self.read_stopped_at: Optional[str] = None
        self._poses: list = []          # heap of the best `top`: ((rank score, -order), ...)
        self.seconds = 0.0
        self.complete = False
        self._started = False
        self.n_conformers = 0

    def _chunks(self):
        """The library's chunks as they are read, each one's read errors kept for its
        ChunkResult (run); a read that raises sets read_stopped_at."""
        chunks = _library_items(self.library, chunk=self.chunk, errors=self._read_errors,
                                read=self.read, stored=self._stored, **self.reading)
        last, n = None, 0
        with contextlib.closing(chunks):    # a run stopped part way closes its files now
            while True:
                try:
                    items = next(chunks, None)
                except Exception:
                    after = "" if last is None else \
                        f", after molecule {last.order + 1}, {last.where()}"
                    self.read_stopped_at = f"reading library chunk {n + 1}{after}"
                    raise
                if items is None:
                    return
                n, last = n + 1, items[-1]
                self._chunk_read_errors[items[0].order] = \
                    self._read_errors[self._read_errors_given:]
                self._read_errors_given = len(self._read_errors)
                yield items

    def is_stored(self, error: RecordError) -> Optional[str]:
        """The .surf library that stored `error` when it was prepared (a record that
        failed then, reported again by this screen but no failure of it); None for an
        error of this run."""
        return self._stored.get(stored_key(error))

    def failed_here(self, result: "ScreenResult") -> bool:
        """Whether anything failed in this run (what the command line's exit status
        says): an error, or a molecule left unranked, that no library stored."""
        return any(not self.is_stored(e) for e in result.errors) or any(
            h.rank is None and not self.is_stored(RecordError(h.source, h.index, h.name,
                                                              h.error))
            for h in result.hits)

    def read_errors_left(self) -> List[RecordError]:
        """The library's read errors no ChunkResult gave (ChunkResult.read_errors): said
        after the last chunk was read (a file's last records, a .surf's stored errors),
        or of chunks read but never finished (a run stopped part way)."""
        return [e for errors in self._chunk_read_errors.values() for e in errors] + \
            self._read_errors[self._read_errors_given:]

    def run(self) -> Iterator[ChunkResult]:
        """ChunkResults as they finish (in library order locally, as workers finish on a
        cluster). A Screen runs once: its hits are of that run (a second run would
        count every molecule twice)."""
        if self._started:
            raise RuntimeError("this Screen has already run (result() ranks what it did); "
                               "make a new Screen to screen again")
        self._started = True
        t0 = time.perf_counter()
        try:
            if self.scheduler is None:
                source = _local_chunks(self.query, self._chunks(), self.settings,
                                       self.pose_above)
            else:
                source = _dask_chunks(self.scheduler, self.query, self._chunks(),
                                      self.settings, self.pose_above)
            for result in source:
                if result.hits:
                    result.read_errors = self._chunk_read_errors.pop(result.hits[0].order, [])
                self._add(result)
                yield result
            self.complete = True
        finally:
            self.seconds += time.perf_counter() - t0

    def pose_above(self) -> float:
        """The rank score a molecule must beat for its pose to be kept: that of the
        top-th best so far (ties keep the earlier molecule), -1 until there are top."""
        if self.top and len(self._poses) >= self.top:
            return self._poses[0][0][0]
        return -1.0 if self.top else float("inf")

    def _add(self, result: ChunkResult) -> None:
        self.n_conformers += result.n_conformers
        self.errors.extend(result.errors)
        self.notes.extend(result.notes)
        for hit in result.hits:
            if hit.pose is not None:
                key = (hit.rank_score, -hit.order)
                if len(self._poses) < self.top:
                    heapq.heappush(self._poses, (key, hit.order, hit))
                elif key > self._poses[0][0]:
                    _, _, dropped = heapq.heapreplace(self._poses, (key, hit.order, hit))
                    dropped.pose = None
                else:
                    hit.pose = None
            self.hits.append(hit)

    def result(self) -> ScreenResult:
        """The hits ranked by similarity, or tversky (rank_by_tversky; ties: library
        order); failed molecules last, without a rank. Its errors are those of what was
        screened: a run stopped part way leaves out the read errors of chunks read ahead
        (threads > 1 reads the next while one is aligned) and never given, which
        read_errors_left() still has."""
        scored = sorted((h for h in self.hits if h.n_conformers or not h.error),
                        key=Hit.sort_key)
        failed = sorted((h for h in self.hits if not (h.n_conformers or not h.error)),
                        key=lambda h: h.order)
        for rank, hit in enumerate(scored, 1):
            hit.rank = rank
        for hit in failed:
            hit.rank = None
        left = {id(e) for e in self.read_errors_left()} if not self.complete else set()
        errors = [e for e in self._read_errors if id(e) not in left] + self.errors
        return ScreenResult(hits=scored + failed, errors=_unique(errors),
                            query_name=self.query_name, n_query_conformers=len(self.query),
                            seconds=self.seconds, complete=self.complete,
                            notes=self.query_notes + self.library_notes + self.notes)


def _unique(errors: list) -> list:
    seen, out = set(), []
    for e in errors:
        key = (e.source, e.index, e.message)
        if key not in seen:
            seen.add(key)
            out.append(e)
    return out


def query_conformers_of(query, conformers: int, **reading) -> tuple:
    # query_conformers under a name that Screen's and screen()'s parameter
    # query_conformers does not hide
    return query_conformers(query, conformers, **reading)


def screen(query, library, *, top: int = DEFAULT_TOP, conformers: int = 0,
           query_conformers: int = 0, threads: int = 0, scheduler=None,
           chunk: int = DEFAULT_CHUNK, progress: Optional[Callable] = None,
           **options) -> ScreenResult:
    """Every molecule of `library` aligned onto `query` and ranked by similarity (by
    tversky with rank_by_tversky=True: a fragment library against a larger query).

    query: a molecule file (its first molecule, with its conformers: records after the
    first with the same name), a Molecule, an RDKit Mol (each of its conformers), a
    PreparedMolecule, or a list of these (conformers of one query). library: molecule
    files (.sdf .mol2 .smi ..., also .gz), prepared libraries (.surf, `surfalign
    prepare`), or a list (any iterable, taken once) of Molecule / RDKit Mol (each of
    its conformers) / PreparedMolecule (aligned as prepared), or one of these; the
    records of read_molecules in such a list are grouped into molecules as their file's
    are (consecutive records of one name and constitution). top: the
    best poses kept (Hit.pose, Hit.mol()). conformers: K generated per library molecule,
    in place of its records (0: its records); query_conformers: K generated for the
    query, added to its own (its record, often the bioactive conformation, is kept; 0:
    its own alone). threads: cores (0: all; on a cluster, per task). scheduler: a Dask scheduler address
    ('tcp://host:8786') or a distributed.Client, to run the chunks as tasks there.
    progress(done, total): called after each chunk (total None when unknown).
    options: preparation (spacing, probe_radius, ...) and matching options, as
    surfalign.align takes them; a .surf library's own preparation options are used.
    Returns a ScreenResult; bad records are in its errors and the rest ranked. A
    library of which nothing could be read (a file that does not exist, of an unknown
    type, empty) raises InputError naming it, as an unreadable query does.
    Interrupted (Ctrl-C), it raises KeyboardInterrupt and returns nothing: to keep what
    was done, run a surfalign.Screen (iterate its run(), then its result())."""
    run = Screen(query, library, top=top, conformers=conformers,
                 query_conformers=query_conformers, threads=threads, scheduler=scheduler,
                 chunk=chunk, **options)
    total = count_molecules(run.library) if progress else None
    done = 0
    for result in run.run():
        done += sum(h.n_records for h in result.hits)   # total counts records, as the CLI
        if progress:
            progress(done, total)
    result = run.result()
    if result.errors and not result.hits:
        # nothing was read: a path mistaken is said as the CLI says it (exit 2), not
        # returned as a result of no hits (a molecule that failed is a hit, unranked)
        raise InputError(_no_library(result.errors))
    return result


def _embedded_query_note(query: list, name: str, generated: int, front_end: str) -> List[str]:
    """The advice for a query of one conformer that surfalign embedded itself (SMILES,
    a 2D record): one random ETKDG shape is a guess at the bound one, and a flexible
    query then misses library molecules its other shapes would fit. [] otherwise."""
    from .chem import option_advice
    if generated or len(query) != 1 or not query[0].molecule.embedded:
        return []
    return [f"{name}: a single conformer embedded in 3D by ETKDG, a guess at its bound "
            f"shape; {option_advice(front_end, 'query_conformers', 10)} scores each "
            "library molecule on the best of several"]


def _reading_notes(paths: list, reading: dict, front_end: str) -> List[str]:
    """The note of a screen of .surf libraries only, with reading options away from
    their defaults: they read the query; a library's molecules were read and prepared
    when it was made. [] otherwise."""
    from .chem import option_advice
    from .library import is_library
    if not (paths and all(is_library(p) for p in paths)):
        return []
    away = (("add_hs", not reading["add_hs"]), ("embed", reading["embed"]),
            ("max_atoms", reading["max_atoms"] != DEFAULT_MAX_ATOMS))
    given = [option_advice(front_end, k, reading[k]) for k, differs in away if differs]
    if not given:
        return []
    return [f"{', '.join(given)}: the query is read so; the .surf library's molecules are "
            "as they were prepared"]


def _unfinished_notes(lib, front_end: str) -> List[str]:
    """A note per source whose prepare into the open Library `lib` stopped part way
    (Library.unfinished): the records after those it holds were never prepared, and a
    screen of it ranks less than the source holds."""
    again = "run `surfalign prepare` again" if front_end == "cli" else \
        "call surfalign.prepare_library again"
    return [f"{lib.path}: the prepare of {source} stopped "
            + (f"after record {n}" if n else "before any of its records was stored")
            + f" (interrupted?); {again} with the same inputs to finish it"
            for source, n in lib.unfinished()]


def _refuse_prepared_twice(libraries: list, files: list) -> None:
    """Raises RepeatedInput when a molecule file is given beside a .surf library
    prepared from it: its molecules would be ranked twice, once from each (the test of
    refuse_repeated, across the two kinds of library)."""
    from .files import RepeatedInput, same_file
    from .library import Library
    if not (libraries and files):
        return
    for path in libraries:
        with Library(path) as lib:
            stored = lib.sources()
        # a source is its file as given where the library was prepared: from another
        # directory it is found beside the library, where a library is usually made
        here = os.path.dirname(os.fspath(path))
        stored |= {os.path.join(here, s) for s in stored if not os.path.isabs(s)}
        for f in files:
            if any(same_file(f, s) for s in stored):
                raise RepeatedInput(f"{f} is given beside {path}, which was prepared from "
                                    "it: each of its molecules would be ranked twice (give "
                                    "one of them)")


def _no_library(errors: List[RecordError]) -> RecordError:
    first = errors[0]
    if len(errors) == 1:
        return first
    # the others by name only: their reasons are much alike (a list of SMILES strings)
    more = ", ".join(e.where() for e in errors[1:4]) + (", ..." if len(errors) > 4 else "")
    others = counted(len(errors) - 1, "more error")
    return replace(first, message=f"{first.message} (and {others}: {more})")


# --------------------------------------------------------------------------- Dask

def dask_client(scheduler):
    """A distributed.Client for an address (or the Client given); a clear error when
    dask.distributed is not installed."""
    try:
        import distributed
    except ImportError:
        raise RuntimeError("a Dask scheduler needs dask.distributed: pip install "
                           "'surfalign[cluster]' (or dask[distributed])") from None
    if isinstance(scheduler, distributed.Client):
        return scheduler, False
    try:
        return distributed.Client(scheduler, timeout="20s"), True
    except (OSError, TimeoutError) as e:
        raise RuntimeError(f"cannot reach the Dask scheduler at {scheduler}: "
                           f"{one_line(e)}") from None
    except ValueError as e:         # Dask's own word on an address it cannot parse
        raise RuntimeError(f"'{scheduler}' is not a Dask scheduler address "
                           f"(tcp://HOST:PORT): {one_line(e)}") from None


def _dask_chunks(scheduler, query, chunks, settings: _Settings,
                 pose_above: Callable) -> Iterator[ChunkResult]:
    """screen_chunk of each chunk as a task on the cluster, a bounded number in flight
    (the library is read only as fast as the workers take it). A library that cannot
    be read on: the chunks sent before are finished and given, then the error raised.
    Ctrl-C while this generator runs (sending the first chunks, waiting for one,
    reading the next): every chunk the cluster has finished is given, once, those still
    running are cancelled, and the KeyboardInterrupt raised. (The local screen waits for
    the one chunk it is aligning; here up to two per worker thread are in flight, and
    waiting for them all would not be a stop.) A Ctrl-C while the caller is busy with a
    chunk given (its own loop body) is raised there, not here: this generator is then
    only closed, and the chunks finished meanwhile are not given, as on the local path."""
    import distributed
    client, own = dask_client(scheduler)
    try:
        settings = replace(settings, threads=settings.threads or 1)
        query_future = client.scatter(_Query(list(query)), broadcast=True, hash=False)
        workers = client.nthreads()
        in_flight = max(2, 2 * sum(workers.values()))
        pending = distributed.as_completed()
        sent = {}                   # the futures of chunks not taken yet, in order sent
        taken = None                # the future of the chunk taken next, not given yet

        def send(items):
            future = client.submit(screen_chunk, query_future, items, settings,
                                   pose_above(), pure=False)
            sent[future] = None
            pending.add(future)

        chunks = iter(chunks)
        failed = None               # the error that stopped reading the library
        try:
            try:
                for items in itertools.islice(chunks, in_flight):
                    send(items)
            except Exception as e:  # as below: the chunks sent are finished first
                failed = e
            for future in pending:
                # the future, not its result, is what is tracked: a Ctrl-C before it
                # leaves `sent` or while its result is fetched gives it once all the same
                taken = future
                del sent[future]
                try:
                    nxt = None if failed is not None else next(chunks, None)
                except Exception as e:
                    # the next chunk cannot be read: the chunks in flight, read before
                    # it, are still finished and given, then the error is raised
                    failed, nxt = e, None
                if nxt is not None:
                    send(nxt)
                # one statement, no call between it and the yield: given, or still taken
                result, taken = future.result(), None
                yield result
                future.release()
        except KeyboardInterrupt:
            others = [f for f in sent if f is not taken]
            finished = [f for f in others if f.status == "finished"]
            client.cancel([f for f in others if f.status != "finished"])
            if taken is not None:
                yield taken.result()
            for future in finished:
                yield future.result()
            raise
        if failed is not None:
            raise failed
    finally:
        if own:
            client.close()


__all__ = ["CSV_COLUMNS", "DEFAULT_CHUNK", "DEFAULT_TOP", "SCORE_FIELDS", "ChunkResult", "Hit",
           "Screen", "ScreenResult", "count_molecules", "dask_client", "query_conformers",
           "screen", "screen_chunk"]
