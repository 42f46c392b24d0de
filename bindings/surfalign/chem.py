"""Reading molecules: the atoms a surface is built from, with names, radii and charges.

SDF/MOL, MOL2, PDB and SMILES go through RDKit; PQR and XYZR carry their own radii
(and, for PQR, charges), and their lines are read by the engine's rule
(surfalign/atom_files.hpp), the one surfalign-engine reads them by. A file gives a sequence of records and each
record becomes either a `Molecule` or a `RecordError`, so one bad record never stops the
others. Checks made here are the ones the engine cannot phrase for a chemist: a 2D
drawing, non-finite coordinates, atoms on top of each other, an element without a
radius. Radii are Bondi's (see `surfalign.radii`).
"""

from __future__ import annotations

import contextlib
import io
import logging
import math
import os
import re
import threading
import time
import zlib
from dataclasses import dataclass
from typing import Callable, Iterator, List, Optional, Tuple, Union

import numpy as np
from rdkit import Chem, rdBase
from rdkit.Chem import AllChem

from . import _engine
from .radii import VDW_RADII

# File name ending -> format.
FORMATS = {
    ".sdf": "sdf", ".sd": "sdf", ".mol": "sdf",
    ".mol2": "mol2",
    ".pdb": "pdb", ".ent": "pdb",
    ".pqr": "pqr",
    ".xyzr": "xyzr",
    ".smi": "smiles", ".smiles": "smiles",
}

EMBED_SEED = 0xF00D          # ETKDG seed: the same SMILES always gives the same conformer
# s, wall-clock bound of one molecule's ETKDG embedding, both tries together. Some
# library molecules carry stereochemistry no geometry satisfies (a caged DUD-E decoy
# retried for hours); a drug-sized molecule embeds ten conformers in well under a
# second, so only such hopeless cases reach the bound. RDKit's bound stops the whole
# call, so such a molecule gets no conformer at all (not the ones found by then): a
# SMILES record is reported as one that could not be embedded, a record with
# coordinates keeps them as its one conformer (conformers.generate_conformers); every
# other molecule stays seeded. This is the one explanation of the bound: the
# docstrings and README say what it does and refer here for why.
EMBED_TIMEOUT = 30.0
# The engine's limit of a record, which surfalign-engine reads by too (validate.hpp):
# records with more atoms (hydrogens included) are refused unless the caller raises it
# (drug-sized molecules).
DEFAULT_MAX_ATOMS = _engine.DEFAULT_MAX_ATOMS
# Whose words a reading message's advice is in: the keyword arguments of the Python API
# (embed=True) or the options of the command line (--embed), the same option either way.
FRONT_ENDS = ("python", "cli")


def option_advice(front_end: str, keyword: str, value=None) -> str:
    """A reading option as `front_end` spells it: keyword "max_atoms" is max_atoms=N in
    Python and --max-atoms N on the command line (a flag, value True: embed=True,
    --embed; False: surface_hydrogens=False, --no-surface-hydrogens; no value: the name
    alone). The one rule of the advice in reading's and a library's messages, so that a
    Python caller is never told of a command-line option."""
    if front_end not in FRONT_ENDS:
        raise ValueError(f"front_end must be one of {', '.join(FRONT_ENDS)}, not "
                         f"{front_end!r}")
    if front_end == "cli":
        flag = "--" + keyword.replace("_", "-")
        if value is False:
            return "--no-" + flag[2:]
        return flag if value is None or value is True else f"{flag} {value}"
    return keyword if value is None else f"{keyword}={value!r}"


# What reading a file can raise part way: a damaged deflate stream is a zlib.error,
# which is neither an OSError nor an EOFError.
_READ_ERRORS = (OSError, EOFError, zlib.error)


_SIZE_MAX = 2 ** 64 - 1         # the engine's size_t: a larger limit is no limit


def _too_many_atoms(record, max_atoms: Optional[int], front_end: str):
    """The record, or a RecordError when it has more than max_atoms atoms (None: no
    limit): read_molecules' max_atoms."""
    if not isinstance(record, Molecule):
        return record
    message = _atom_limit(record.n_atoms, max_atoms, front_end)
    return RecordError(record.source, record.index, record.name, message) if message else record


def _atom_limit(n_atoms: int, max_atoms: Optional[int], front_end: str) -> Optional[str]:
    """Why n_atoms are more than read_molecules' max_atoms allows (None: within it, or
    no limit): the engine's one message for both front ends."""
    if max_atoms is None:
        return None
    return _engine.too_many_atoms(n_atoms, min(max_atoms, _SIZE_MAX),
                                  option_advice(front_end, "max_atoms", max_atoms),
                                  option_advice(front_end, "max_atoms")) or None


def one_line(text) -> str:
    """A message on one line (what every error report prints)."""
    return " ".join(str(text).split())


def counted(n: int, noun: str) -> str:
    """'1 molecule', '3 molecules', '0 errors': a count with its noun (plural in -s), for
    every message and page that counts something."""
    return f"{n} {noun}{'' if n == 1 else 's'}"


def record_where(source: str, index: Optional[int], name: Optional[str] = None) -> str:
    """'lib.sdf record 3 (aspirin)': a record as every message names it (index 0-based,
    said from 1; None: the file as a whole)."""
    if index is None:
        return source
    return f"{source} {record_number(index, name)}"


def record_number(index: int, name: Optional[str] = None) -> str:
    """'record 3 (aspirin)': a record of a file already named, as record_where says it."""
    return f"record {index + 1}" + (f" ({name})" if name else "")


# The source of a Molecule made from an RDKit Mol in Python (Molecule.from_rdkit): no
# file, so no record index to look it up by.
RDKIT_SOURCE = "<rdkit>"


class InputError(ValueError):
    """A molecule file or record that cannot be used. `str()` names the file and record."""

    def __init__(self, error: "RecordError"):
        super().__init__(str(error))
        self.error = error


@dataclass(frozen=True)
class RecordError:
    """Why one record (or, with index None, a whole file) could not be read."""

    source: str
    index: Optional[int]        # 0-based record index; None when the file as a whole failed
    name: Optional[str]
    message: str

    @classmethod
    def of(cls, e: Exception, source: str, index: Optional[int], name: Optional[str]):
        """The RecordError of an exception raised for that record: an InputError's own,
        else its message on one line."""
        if isinstance(e, InputError):
            return e.error
        return cls(source, index, name, one_line(e))

    def where(self) -> str:
        return record_where(self.source, self.index, self.name)

    def __str__(self) -> str:
        return f"{self.where()}: {self.message}"


@dataclass(eq=False)    # equal to itself, hashable: == of its arrays would raise
class Molecule:
    """One record: atoms with coordinates (Å), van der Waals radii and elements."""

    name: str
    source: str
    index: int                  # 0-based position of the record in its file
    xyz: np.ndarray             # (n, 3) float64, C-contiguous
    radii: np.ndarray           # (n,) float64
    elements: tuple
    charges: Optional[np.ndarray] = None   # partial charges from the file, if it has them
    mol: Optional[Chem.Mol] = None         # None for PQR and XYZR
    hydrogens_added: int = 0
    embedded: bool = False                 # coordinates made by ETKDG, not read
    warnings: tuple = ()                   # what a user should know about this record

    @property
    def n_atoms(self) -> int:
        return len(self.xyz)

    def __getstate__(self):
        return {**self.__dict__, "mol": mol_state(self.mol)}

    def __setstate__(self, state):
        self.__dict__.update(state, mol=mol_from_state(state["mol"]))

    def __repr__(self) -> str:      # a notebook shows it: what it is, not its arrays
        added = f", {self.hydrogens_added} H added" if self.hydrogens_added else ""
        embedded = ", embedded" if self.embedded else ""
        return (f"Molecule({self.name!r}, {self.n_atoms} atoms{added}{embedded}, "
                f"{record_where(self.source, self.index)})")

    @classmethod
    def from_rdkit(cls, mol: Chem.Mol, name: Optional[str] = None, *, add_hs: bool = True,
                   embed: bool = False) -> "Molecule":
        """A Molecule from an RDKit Mol with a conformer; raises InputError if unusable."""
        if name is None:
            name = mol.GetProp("_Name") if mol.HasProp("_Name") else ""
        ctx = _Context(source=RDKIT_SOURCE, stem="molecule", fmt="rdkit", add_hs=add_hs,
                       embed=embed)
        result = _from_rdkit(ctx, 0, name or "molecule_1", Chem.Mol(mol))
        if isinstance(result, RecordError):
            raise InputError(result)
        return result


def heavy_formula(elements) -> tuple:
    """What the records of one molecule share: its heavy atoms' elements, sorted.
    Hydrogens, charges, bonds and the atoms' order may differ: DUD-E, LigPrep and Epik
    write a compound's protonation states and tautomers as consecutive records of one
    name (DUD-E's in another atom order), scored as one molecule by its best."""
    return tuple(sorted(e for e in elements if e != "H"))


def heavy_skeleton(mol: Optional[Chem.Mol]) -> Optional[tuple]:
    """The constitution the records of one molecule share beyond heavy_formula: (the
    graph of its heavy atoms, as a canonical SMILES with every bond single and no
    charge, aromaticity, hydrogen, isotope or stereo; its number of π bonds, the double
    bonds of a Kekulé form and triple bonds twice, None without a Kekulé form). A compound's
    protonation states and tautomers (other hydrogens, charges and bond orders; DUD-E's)
    share both, a deuterated record its parent's; isomers of one formula sharing a name
    (three C8H8O2 acids all "Untitled") differ in the graph, naphthalene and tetralin
    in the π bonds. None without bonds (PQR, XYZR) or when RDKit cannot write it."""
    if mol is None:
        return None
    try:
        with rdkit_messages():
            graph = Chem.RWMol(Chem.RemoveAllHs(mol, sanitize=False))    # [2H] too
            for atom in graph.GetAtoms():
                atom.SetFormalCharge(0)
                atom.SetIsAromatic(False)
                atom.SetNumExplicitHs(0)
                atom.SetNoImplicit(True)
                atom.SetIsotope(0)
                atom.SetChiralTag(Chem.ChiralType.CHI_UNSPECIFIED)
            for bond in graph.GetBonds():
                bond.SetBondType(Chem.BondType.SINGLE)
                bond.SetIsAromatic(False)
                bond.SetStereo(Chem.BondStereo.STEREONONE)
            graph.UpdatePropertyCache(strict=False)
            return Chem.MolToSmiles(graph, isomericSmiles=False), _pi_bonds(mol)
    except (RuntimeError, ValueError):
        return None


def _pi_bonds(mol: Chem.Mol) -> Optional[int]:
    """The π bonds of a Kekulé form of mol (heavy_skeleton); None when it has no
    Kekulé form (a record read unsanitised)."""
    kekule = Chem.Mol(mol)
    try:
        Chem.Kekulize(kekule, clearAromaticFlags=True)
    except (RuntimeError, ValueError, Chem.KekulizeException):
        return None
    order = {Chem.BondType.DOUBLE: 1, Chem.BondType.TRIPLE: 2}
    return sum(order.get(b.GetBondType(), 0) for b in kekule.GetBonds())


@dataclass(frozen=True)
class SkippedRecord:
    """A record read_molecules passed over because its `skip` said so: where it is, its
    name, heavy_formula and heavy_skeleton, neither embedded nor given hydrogens (a
    resumed `prepare` passes over the records its library already holds, which a SMILES
    file would embed again)."""

    source: str
    index: int
    name: str
    formula: tuple
    skeleton: Optional[tuple] = None


Record = Union[Molecule, RecordError, SkippedRecord]


def is_rdkit_mol(obj) -> bool:
    """obj is an RDKit Mol (or RWMol): the one test of every function that also takes
    surfalign's own molecules."""
    return isinstance(obj, Chem.Mol)


def mol_state(mol: Optional[Chem.Mol]) -> Optional[bytes]:
    """An RDKit Mol as pickled bytes with all its properties: RDKit's own pickle keeps
    none by default (not the name, nor the SD properties a pose is written with), so a
    Molecule sent to a Dask worker or a pickled PreparedMolecule would lose them."""
    return None if mol is None else mol.ToBinary(Chem.PropertyPickleOptions.AllProps)


def mol_from_state(state: Optional[bytes]) -> Optional[Chem.Mol]:
    return None if state is None else Chem.Mol(state)


def read_molecules(path: Union[str, os.PathLike], *, add_hs: bool = True,
                   embed: bool = False, max_atoms: Optional[int] = None,
                   front_end: str = "python",
                   skip: Optional[Callable[[SkippedRecord], bool]] = None) -> Iterator[Record]:
    """Yields one Molecule or RecordError (or SkippedRecord, see skip) per record of a
    molecule file.

    The format follows the file name (.sdf .sd .mol .mol2 .pdb .ent .pqr .xyzr .smi
    .smiles), each also gzip-compressed with .gz after it (DUD-E ships .mol2.gz).
    SDF, MOL2 and SMILES files are read a record at a time (a library of millions of
    records is never held in memory); the others whole. add_hs: add missing hydrogens
    with coordinates (RDKit formats only). embed: build 3D coordinates with ETKDG for
    records that are 2D drawings. max_atoms: a record with more atoms (hydrogens
    included) is a RecordError (None: no limit; the command line's --max-atoms,
    DEFAULT_MAX_ATOMS). front_end: whose option names the errors' advice uses, "python"
    (embed=True) or "cli" (--embed; what the command line reads with), FRONT_ENDS.
    skip(SkippedRecord): asked of each record of an RDKit format that parses, with its
    place, name and formula, before it is embedded or given hydrogens; True yields it
    as that SkippedRecord.
    """
    option_advice(front_end, "embed", True)    # an unknown front end: before any record
    if max_atoms is not None:
        from .align import whole_number
        max_atoms = whole_number("max_atoms", max_atoms, 1)
    source = os.fspath(path)
    fmt, stem = file_format(source)
    if os.path.isdir(source):           # `surfalign align ref.sdf ligands/` (no glob)
        yield RecordError(source, None, None, "a directory, not a molecule file (give "
                                              "its files, e.g. DIR/*.sdf)")
        return
    if fmt is None:
        known = " ".join(sorted(FORMATS))
        # a prepared library given where molecules are read (align, multi, prepare)
        hint = ("; a .surf library of `surfalign prepare` is the LIBRARY of `surfalign "
                "screen QUERY LIB.surf`, never its query"
                if _extension(source) == ".surf" else _smiles_hint(source))
        yield RecordError(source, None, None,
                          f"unknown file type '{_extension(source) or source}' "
                          f"(known: {known}, each also as .gz){hint}")
        return
    try:
        stream = _open_binary(source)
        head, failed = _read_head(stream)
    except _READ_ERRORS as e:
        head, failed = b"", e
    if failed is not None and not head:
        yield RecordError(source, None, None, f"cannot read the file: {_read_error(failed)}")
        return
    try:
        if not head.strip():
            yield RecordError(source, None, None, "empty file")
            return
        if head.startswith((b"\xff\xfe", b"\xfe\xff")):     # Windows' "Unicode"
            yield RecordError(source, None, None, "UTF-16 text, which molecule files are "
                                                  "not: save it as UTF-8 or ASCII")
            return
        if head.startswith(b"\x1f\x8b"):     # gzip's magic, in a file named without .gz
            yield RecordError(source, None, None, "gzip-compressed, but not named .gz: "
                                                  f"name it {os.path.basename(source)}.gz")
            return
        if b"\0" in head:
            yield RecordError(source, None, None, "a binary file, not a molecule file")
            return
        head = _without_bom(head)
        ctx = _Context(source=source, stem=stem, fmt=fmt, add_hs=add_hs, embed=embed,
                       front_end=front_end, skip=skip, max_atoms=max_atoms)
        lines = _lines(head, stream, failed)
        last = None         # the last record read: where a file that broke stopped
        try:
            records = _LINE_READERS[fmt](ctx, lines) if fmt in _LINE_READERS else \
                _READERS[fmt](ctx, list(lines))
            for record in records:
                if record.index is not None:
                    last = record
                yield _too_many_atoms(record, max_atoms, front_end)
        except _ReadFailure as e:
            # said by the record, so that the user knows which were read and which not
            where = (f"after {record_number(last.index, last.name)}" if last is not None
                     else "before any record was read")
            yield RecordError(source, None, None,
                              f"cannot read the rest of the file {where}: {e}")
    finally:
        stream.close()


def _smiles_hint(source: str) -> str:
    """What to say of a name of no known file type that is no file but reads as SMILES
    (`screen(query, ["CCO", ...])`, `surfalign align ref.sdf CCO`): molecules are read
    from files, and SMILES from a .smi file, where each is embedded in 3D."""
    if not source.strip() or os.path.lexists(source):
        return ""
    with rdkit_messages():
        mol = Chem.MolFromSmiles(source)
    if mol is None or not mol.GetNumAtoms():
        return ""
    return (f"; '{source}' reads as SMILES, but molecules are read from files: write "
            "SMILES to a .smi file, one per line with its name after it")


def count_records(path: Union[str, os.PathLike]) -> Optional[int]:
    """The number of records of an SDF, MOL2, SMILES or PDB file (also .gz), counted by
    the rule that splits it into records for reading (_split_sdf, _split_mol2,
    _smiles_lines, _pdb_records) without parsing a molecule (for a progress line); None
    for another format or a file that cannot be read."""
    source = os.fspath(path)
    fmt, _ = file_format(source)
    if fmt not in _SPLITTERS and fmt not in _WHOLE_SPLITTERS:
        return None
    try:
        with _open_binary(source) as f:
            head, failed = _read_head(f)
            if failed is not None:
                return None
            lines = _lines(_without_bom(head), f)
            if fmt in _SPLITTERS:
                return sum(1 for _ in _SPLITTERS[fmt](lines))
            return len(_WHOLE_SPLITTERS[fmt](list(lines)))     # read whole, as it is read
    except (*_READ_ERRORS, _ReadFailure):
        return None


# Bytes looked at before reading records: enough to tell an empty or binary file.
_SNIFF_BYTES = 1 << 16


def _extension(source: str) -> str:
    """The name's format ending, under a .gz if there is one ('.mol2' of x.mol2.gz)."""
    base = os.path.basename(source).lower()
    if base.endswith(".gz"):
        base = base[:-3]
    return os.path.splitext(base)[1]


def file_format(source: str) -> tuple:
    """(format or None, name stem) of a molecule file name: the ending, under a .gz if
    there is one, says the format."""
    base = os.path.basename(source)
    if base.lower().endswith(".gz"):
        base = base[:-3]
    stem, ext = os.path.splitext(base)
    return FORMATS.get(ext.lower()), stem or "molecule"


def _without_bom(head: bytes) -> bytes:
    # a byte order mark (Windows editors write one) is no part of the first record:
    # it went into the first molecule's name, and so into every output naming it
    return head[3:] if head.startswith(b"\xef\xbb\xbf") else head


def _open_binary(source: str):
    if source.lower().endswith(".gz"):
        import gzip
        return gzip.open(source, "rb")
    return open(source, "rb")


def _read_error(e: BaseException) -> str:
    if isinstance(e, OSError) and e.strerror:
        return e.strerror
    return f"not a valid gzip file ({e})" if "gzip" in type(e).__name__.lower() or \
        isinstance(e, (EOFError, zlib.error)) else str(e)


class _ReadFailure(Exception):
    """The file stopped being readable part way (a truncated or corrupt .gz)."""


# Bytes read at a time, by read1: a .gz that breaks part way loses the bytes of the
# read that failed (gzip returns nothing of it). read() gathers several of gzip's own
# reads into one and lost them all (a whole record before the break); read1 makes one,
# which gives what it decompressed or raises having decompressed nothing new.
_PIECE = 1 << 13


def _read_head(stream) -> tuple:
    """(the first _SNIFF_BYTES of the file or fewer, the read error that stopped it or
    None): what a truncated or damaged .gz gave before it broke is kept."""
    parts, size = [], 0
    while size < _SNIFF_BYTES:
        try:
            piece = stream.read1(_PIECE)
        except _READ_ERRORS as e:
            return b"".join(parts), e
        if not piece:
            break
        parts.append(piece)
        size += len(piece)
    return b"".join(parts), None


_LINE_END = re.compile(r"\r\n|\r|\n")


def _split_lines(text: str) -> List[str]:
    """The lines of a record's text (lines of _lines joined), without their ends, split
    by _lines' rule: str.splitlines would also end a line at a form feed, \\x85 or
    \\u2028 inside a title or a field."""
    lines = _LINE_END.split(text)
    if lines and not lines[-1]:
        lines.pop()
    return lines


def _lines(head: bytes, stream, failed: Optional[BaseException] = None) -> Iterator[str]:
    """The text lines of a file whose first bytes were already read (UTF-8, else
    Latin-1 per line), with their line ends. Every whole line read before the file
    broke (failed: the head's own read error) is given before the _ReadFailure.

    A line ends at LF, CR/LF or a lone CR and nowhere else (bytes.splitlines), the rule
    of surfalign-engine's reader: a line number in an error names the same line in both
    front ends. The readers split a record's text again by the same rule only
    (_split_lines)."""
    pending = head
    while True:
        cut = pending.rfind(b"\n") + 1
        for line in pending[:cut].splitlines(keepends=True):
            yield _decode(line)
        if failed is not None:
            raise _ReadFailure(_read_error(failed))
        parts = [pending[cut:]]     # joined once a line ends: a long line stays linear
        while True:
            try:
                more = stream.read1(_PIECE)
            except _READ_ERRORS as e:
                raise _ReadFailure(_read_error(e)) from None
            parts.append(more)
            if not more or b"\n" in more:
                break
        pending = b"".join(parts)
        if not more:
            break
    for line in pending.splitlines(keepends=True):     # a last line without its end
        yield _decode(line)


def _decode(line: bytes) -> str:
    try:
        return line.decode("utf-8")
    except UnicodeDecodeError:
        return line.decode("latin-1")


def read_molecule(path: Union[str, os.PathLike], **options) -> Molecule:
    """The first record of a file as a Molecule; raises InputError if it cannot be read."""
    for record in read_molecules(path, **options):
        if isinstance(record, RecordError):
            raise InputError(record)
        return record
    raise InputError(RecordError(os.fspath(path), None, None, "no molecule in the file"))


# --------------------------------------------------------------------------- internals

@dataclass
class _Context:
    source: str
    stem: str
    fmt: str
    add_hs: bool
    embed: bool
    front_end: str = "python"     # FRONT_ENDS: whose option names the advice uses
    skip: Optional[Callable[[SkippedRecord], bool]] = None    # read_molecules' skip
    max_atoms: Optional[int] = None     # read_molecules' max_atoms

    def default_name(self, index: int, one_record: bool = False) -> str:
        # A file that holds a single record (XYZR, PQR, PDB without MODELs, MOL) is named
        # after the file, as the native surfalign-engine does; records of a multi-record
        # file are numbered from 1.
        return self.stem if one_record else f"{self.stem}_{index + 1}"

    def error(self, index: Optional[int], name: Optional[str], message: str) -> RecordError:
        return RecordError(self.source, index, name, message)


# An RDKit invariant (an element it does not know, a record cut short) is logged in a
# frame of a dozen lines around its one line of reason: its kind, where in RDKit's
# sources, the failed expression, a stack trace. Only the reason says anything to a
# chemist; the frame would be taken for it ("Post-condition Violation").
_INVARIANT_FRAME = re.compile(r"(Pre-condition|Post-condition|Invariant) Violation$"
                              r"|Range Error$|Violation occurred on line |Failed Expression: "
                              r"|Stacktrace:$|-+$|\d+# ")


class RDKitMessages(logging.Handler):
    """RDKit's log lines (timestamps and "ERROR:" taken off, each line once), collected
    instead of printed; with `echo`, each new line is also passed to echo(line)."""

    def __init__(self, echo=None, own_thread: bool = False):
        super().__init__(logging.DEBUG)
        self.lines: list = []
        self.echo = echo
        # own_thread: only what this thread's RDKit calls say (a record being written
        # while worker threads perceive others); the rest goes to the block around it
        self.opener = threading.get_ident()
        self.thread = self.opener if own_thread else None

    def emit(self, record):
        # Installed is the innermost block's handler, whichever thread opened it. A line
        # goes to the innermost block its own thread opened (blocks of other threads
        # interleave on the stack: a worker's perception block must not take the main
        # thread's messages, such as the warning by which interruptible sees a Ctrl-C),
        # else to the innermost block that takes any thread.
        handlers = list(reversed(_HANDLERS)) if self in _HANDLERS else [self]
        for handler in handlers:
            if handler.opener == record.thread:
                handler.collect(record)
                return
        for handler in handlers:
            if handler.thread is None or handler.thread == record.thread:
                handler.collect(record)
                return
        self.collect(record)

    def collect(self, record):
        for line in record.getMessage().splitlines():
            line = re.sub(r"^\[\d\d:\d\d:\d\d\]\s*", "", line).strip()
            line = re.sub(r"^ERROR:\s*", "", line)
            if _INVARIANT_FRAME.match(line):
                continue
            if line and line.strip("*") and line not in self.lines:
                self.lines.append(line)
                if self.echo is not None:
                    self.echo(line)

    def first(self, default: Optional[str]) -> Optional[str]:
        # These say where RDKit gave up, not why.
        useful = [l for l in self.lines
                  if not l.startswith(("moving to the", "Could not sanitize molecule"))]
        return useful[0] if useful else default

    def sanitize_failed(self) -> bool:
        return any(l.startswith("Could not sanitize molecule") for l in self.lines)


# The handlers of the rdkit_messages blocks now open, innermost last; RDKit's C++ streams
# are redirected while there is one.
_HANDLERS: list = []
_SAVED: list = []


@contextlib.contextmanager
def rdkit_messages(echo=None, own_thread: bool = False):
    """Collects RDKit's log (errors and info; its warnings muted) in a RDKitMessages
    instead of letting RDKit print to the C++ stderr, so that each record ends in at
    most one line of ours. Blocks nest: the innermost one collects, or with own_thread
    only what the thread that opened it logs (the rest goes to the next block out)."""
    logger = logging.getLogger("rdkit")
    handler = RDKitMessages(echo, own_thread)
    if not _HANDLERS:
        _SAVED[:] = [(logger.handlers[:], logger.propagate, logger.level, rdBase.LogStatus())]
        rdBase.LogToPythonLogger()
        logger.propagate = False
        logger.setLevel(logging.DEBUG)
        rdBase.DisableLog("rdApp.warning")
    _HANDLERS.append(handler)
    logger.handlers[:] = [handler]
    try:
        yield handler
    finally:
        _HANDLERS.remove(handler)       # its own: another thread's block may be above it
        if _HANDLERS:
            logger.handlers[:] = [_HANDLERS[-1]]
        else:
            handlers, propagate, level, status = _SAVED.pop()
            logger.handlers[:], logger.propagate = handlers, propagate
            logger.setLevel(level)
            rdBase.LogToCppStreams()
            if "rdApp.warning:enabled" in status:
                rdBase.EnableLog("rdApp.warning")


@contextlib.contextmanager
def interruptible(log: RDKitMessages):
    """Around an RDKit embedding in a rdkit_messages block. RDKit's embedding catches
    Ctrl-C itself: it stops, returns no conformer and says so as a warning (which the
    block mutes), and the signal never reaches Python. Here its warnings are collected
    too, and the Ctrl-C is raised as the KeyboardInterrupt it was, so that a run stops
    instead of taking it for a molecule that cannot be embedded."""
    muted = "rdApp.warning:disabled" in rdBase.LogStatus()
    rdBase.EnableLog("rdApp.warning")
    try:
        yield
    finally:
        if muted:
            rdBase.DisableLog("rdApp.warning")
    if any(line.startswith("Interrupted") for line in log.lines):
        raise KeyboardInterrupt


def _first_line(text: str) -> str:
    # any line end: a file of old Mac line ends (CR alone) is one "line" to split("\n")
    return (_split_lines(text) or [""])[0].strip()


# SDF ---------------------------------------------------------------------------------

# A molfile's counts line (V2000 or V3000), which follows its three header lines.
_COUNTS_LINE = re.compile(r"^[ \d]{6}.*V[23]000\s*$")

UNTERMINATED_RECORD = "the record before it has no $$$$ line: read as a record of its own"
# Said in an SD record surfalign writes (its surfalign_note field; views.sd_record) when
# RDKit reads it back only unsanitised, as it read the input. An SD record that does not
# sanitise is refused, but one whose surfalign_note field is this note is read as its
# input was: unsanitised (the note quoted in another field is no such record).
UNSANITISED_NOTE = ("RDKit reads this record only with sanitize=False, as it read the "
                    "input: its bonds and valences are as the input had them")
_UNSANITISED_FIELD = re.compile(r"^>[^\n]*<surfalign_note>[^\n]*\n" + re.escape(UNSANITISED_NOTE)
                                + r"\r?$", re.MULTILINE)


def carries_unsanitised_note(block: str) -> bool:
    """Whether an SD record's surfalign_note field is UNSANITISED_NOTE."""
    return _UNSANITISED_FIELD.search(block) is not None


def _split_sdf(lines) -> Iterator[tuple]:
    """(block, follows_an_unterminated_record) per record of an SDF, one at a time.
    Every $$$$ line ends a record, one with nothing before it too (an empty block,
    yielded blank): RDKit's SDMolSupplier numbers the records so (its len, suppl[i] and
    GetItemText count it, as a text editor's count of $$$$ lines does), and a record is
    looked up by its number. What follows the last $$$$ is a record only when it is not
    blank (a last line end or blank line is none, to RDKit neither). Molfiles
    concatenated without $$$$ (`cat a.mol b.mol`) are split where a counts line follows
    the previous record's "M  END" by its three header lines; RDKit would read the first
    alone and drop the rest without a word."""
    current = []
    ended = None                # len(current) just after the record's "M  END"
    unterminated = False
    for line in lines:
        if line.strip() == "$$$$":
            yield "".join(current), unterminated
            current, ended, unterminated = [], None, False
            continue
        if ended is not None and len(current) - ended >= 3 and _COUNTS_LINE.match(line):
            start = len(current) - 3
            block = "".join(current[:start])
            if block.strip():
                yield block, unterminated
            current, ended, unterminated = current[start:], None, True
        current.append(line)
        if line.startswith("M  END"):
            ended = len(current)
    block = "".join(current)
    if block.strip():
        yield block, unterminated


def _molblock_problem(block: str) -> Optional[str]:
    """A clearer reason than RDKit's for a V2000 block RDKit refused, if there is one."""
    lines = _split_lines(block)
    if len(lines) < 4:
        return None
    try:
        n_atoms = int(lines[3][0:3])
    except ValueError:
        return None
    for k, line in enumerate(lines[4:4 + n_atoms]):
        try:
            xyz = [float(line[0:10]), float(line[10:20]), float(line[20:30])]
        except ValueError:
            return None
        if not all(math.isfinite(v) for v in xyz):
            return f"NaN or infinite coordinates (atom {k + 1})"
    return None


def _terminated(block: str) -> str:
    """A record's block as RDKit reads one record: its last line ended, a blank line
    (which ends an SD data item, CTfile spec) and "$$$$". A file whose last line has no
    line end, or a writer that leaves out the blank line before $$$$, would otherwise
    have the terminator read into the last data value ('7$$$$', '7\n$$$$'), which the
    poses written carry on, or into the last atom line of a record cut short."""
    lines = _split_lines(block)
    while lines and not lines[-1].strip():
        lines.pop()
    return "\n".join(lines) + "\n\n$$$$\n"


EMPTY_RECORD = "an empty record: no molfile before its $$$$ line"
_NOT_AN_SDF = "not an SDF/MOL file: no V2000 or V3000 molfile record"


def _read_sdf(ctx: _Context, lines) -> Iterator[Record]:
    # The first record that is not empty says whether the file is an SDF at all; the
    # empty ones before it wait for that (a file of $$$$ lines alone is none).
    # RDKit's SDMolSupplier gives an empty record as a None of its own. (Its iteration,
    # and ForwardSDMolSupplier's, then also takes the record after it for part of that
    # one and drops it: that record is read here, by the number suppl[i] gives it.)
    empty: Optional[list] = []      # the empty records before the first molfile; None after
    for index, (block, unterminated) in enumerate(_split_sdf(lines)):
        if not block.strip():
            error = ctx.error(index, None, EMPTY_RECORD)
            if empty is None:
                yield error
            else:
                empty.append(error)
            continue
        if empty is not None:
            if "V2000" not in block and "V3000" not in block:
                yield ctx.error(None, None, _NOT_AN_SDF)
                return
            yield from empty
            empty = None
        # a .mol file holds one molecule: an untitled one is named after the file (a
        # fragment screen's x0091_B.mol is x0091_B, not x0091_B_1)
        name = _first_line(block) or ctx.default_name(
            index, one_record=index == 0 and _extension(ctx.source) == ".mol")
        def parse(sanitize, block=block):
            supplier = Chem.ForwardSDMolSupplier(io.BytesIO(_terminated(block).encode()),
                                                 sanitize=sanitize, removeHs=False)
            return next(iter(supplier), None)

        unsanitised = None
        if carries_unsanitised_note(block):
            # written by surfalign of a record it read unsanitised: read as that one was
            mol, unsanitised = molfile_with_fallback(parse)
            problem = f"RDKit cannot read it: {unsanitised}"
        else:
            with rdkit_messages() as log:
                mol = parse(True)
            verb = "sanitise" if log.sanitize_failed() else "read"
            problem = f"RDKit cannot {verb} it: {log.first('not a molfile record')}"
        if mol is None:
            yield ctx.error(index, name, _molblock_problem(block) or problem)
            continue
        warnings = [w for w in (unsanitised, UNTERMINATED_RECORD if unterminated else None) if w]
        yield _from_rdkit(ctx, index, name, mol, sanitized=unsanitised is None,
                          warning="; ".join(warnings) or None)
    if empty is not None:
        yield ctx.error(None, None, _NOT_AN_SDF)


# MOL2 --------------------------------------------------------------------------------

def _split_mol2(lines) -> Iterator[str]:
    """The @<TRIPOS>MOLECULE records of a MOL2 file, one at a time (what comes before
    the first is not a record)."""
    current = None
    for line in lines:
        if line.startswith("@<TRIPOS>MOLECULE"):
            if current is not None:
                yield "".join(current)
            current = []
        if current is not None:
            current.append(line)
    if current is not None:
        yield "".join(current)


def _mol2_charges(block: str, mol: Chem.Mol) -> Optional[np.ndarray]:
    lines = _split_lines(block)
    if len(lines) > 4 and lines[4].strip().upper() == "NO_CHARGES":
        return None
    if not all(a.HasProp("_TriposPartialCharge") for a in mol.GetAtoms()):
        return None
    return np.array([a.GetDoubleProp("_TriposPartialCharge") for a in mol.GetAtoms()])


def _mol2_counts_problem(lines: list) -> Optional[str]:
    """What is wrong with a MOL2 record's counts line (its atoms and bonds), or None.
    RDKit sizes its tables by these numbers before it reads a line, and a count of -1
    has it allocate without bound, so one that is no whole number from 0 to the
    record's own length is refused here."""
    if len(lines) < 3:
        return None                     # RDKit says what is missing
    for what, text in zip(("atoms", "bonds"), lines[2].split()[:2]):
        try:
            n = int(text)
        except ValueError:
            return f"its counts line gives {text!r} {what}, not a whole number"
        if not 0 <= n <= len(lines):
            return (f"its counts line gives {n} {what}, which a record of {len(lines)} "
                    "lines cannot hold")
    return None


def _read_mol2(ctx: _Context, lines) -> Iterator[Record]:
    index = -1
    for index, block in enumerate(_split_mol2(lines)):
        lines = _split_lines(block)
        name = (lines[1].strip() if len(lines) > 1 else "") or ctx.default_name(index)
        counts = _mol2_counts_problem(lines)
        if counts:
            yield ctx.error(index, name, f"not a valid MOL2 record: {counts}")
            continue
        mol, warning = _parse_with_fallback(
            lambda sanitize: Chem.MolFromMol2Block(block, sanitize=sanitize, removeHs=False))
        if mol is None:
            yield ctx.error(index, name, f"RDKit cannot read it: {warning}")
            continue
        yield _from_rdkit(ctx, index, name, mol, charges=_mol2_charges(block, mol),
                          sanitized=warning is None, warning=warning)
    if index < 0:
        yield ctx.error(None, None, "not a MOL2 file: no @<TRIPOS>MOLECULE record")


def molfile_with_fallback(parse):
    """_parse_with_fallback of a molfile block (an SD record, a library's mol block),
    which surfalign writes of a record it read unsanitised with its aromatic bonds as
    bond type 4. Read unsanitised, those leave their atoms unflagged, where sanitising,
    or the MOL2 file's atom types the record was read from, flag them: the atoms of an
    aromatic bond are made aromatic, as the file says, so the classes (aromatic, the
    colour term's features) are those of the record it was written from."""
    mol, why = _parse_with_fallback(parse)
    if mol is not None and why is not None:
        for bond in mol.GetBonds():
            if bond.GetBondType() == Chem.BondType.AROMATIC:
                bond.SetIsAromatic(True)
                bond.GetBeginAtom().SetIsAromatic(True)
                bond.GetEndAtom().SetIsAromatic(True)
    return mol, why


def _parse_with_fallback(parse):
    """(mol, None) when RDKit reads and sanitises the record; (mol, why) when only the
    unsanitised form reads (crystal ligands with unusual valences: a surface needs only
    elements and coordinates); (None, why) when neither does."""
    with rdkit_messages() as log:
        mol = parse(True)
    if mol is not None:
        return mol, None
    why = log.first("not a valid record")
    with rdkit_messages():
        mol = parse(False)
    if mol is None:
        return None, why
    mol.UpdatePropertyCache(strict=False)
    return mol, f"RDKit could not sanitise it ({why}); read as it is, without sanitising"


# PDB ---------------------------------------------------------------------------------

def _numbered_models(file_lines: list) -> list:
    """The lines of each model, one MODEL/ENDMDL pair (else the whole file) with the
    header lines before the first MODEL leading it, as (line number in the file, line
    with its end) pairs: a record's error names the line of the file."""
    return _models(list(enumerate(file_lines, 1)))


def _models(lines: list) -> list:
    """_numbered_models of (line number, line) pairs."""
    if not any(line.startswith("MODEL") for _, line in lines):
        return [lines]
    header, models, current = [], [], None
    for item in lines:
        line = item[1]
        if line.startswith("MODEL"):
            current = []
        elif line.startswith("ENDMDL"):
            if current is not None:
                models.append(header + current)
            current = None
        elif current is not None:
            current.append(item)
        elif not line.startswith(("ATOM", "HETATM")):
            header.append(item)
    if current:
        models.append(header + current)
    return models


def _pdb_title(lines: list) -> str:
    """The molecule name of a model's lines (COMPND MOLECULE:, else HEADER)."""
    compnd = [l[10:].strip() for l in lines if l.startswith("COMPND")]
    for entry in compnd:
        m = re.match(r"MOLECULE:\s*(.*?);?$", entry)
        if m and m.group(1):
            return m.group(1).strip()
    plain = [c for c in compnd if c and not re.match(r"[A-Z_]+:", c)]
    if plain:
        return plain[0]
    for line in lines:
        if line.startswith("HEADER") and line[10:50].strip():
            return line[10:50].strip()
    return ""


def _has_atoms(lines) -> bool:
    return any(l.startswith(("ATOM", "HETATM")) for l in lines)


def _pdb_records(file_lines: list) -> list:
    """_numbered_models of a PDB file whose blocks each end in an END line: each block
    is read as a file of its own, split into its MODELs. Chem.PDBWriter writes several
    molecules so, END after each, and RDKit stops reading at the first END: the others
    would be lost without a word. A block without atoms (what follows the last END) is
    no record. (A PQR file is one molecule to surfalign-engine, END or not.)"""
    blocks, current = [], []
    for item in enumerate(file_lines, 1):
        if item[1][:6].strip() == "END":
            blocks.append(current)
            current = []
        else:
            current.append(item)
    blocks.append(current)
    return [model for block in blocks if _has_atoms(line for _, line in block)
            for model in _models(block)]


def _read_pdb(ctx: _Context, lines: list) -> Iterator[Record]:
    if not _has_atoms(lines):
        yield ctx.error(None, None, "not a PDB file: no ATOM or HETATM records")
        return
    models = [[line for _, line in model] for model in _pdb_records(lines)]
    for index, model in enumerate(models):
        block = "".join(model)
        name = _pdb_title(model) or ctx.default_name(index, one_record=len(models) == 1)
        mol, warning = _parse_with_fallback(
            lambda sanitize: Chem.MolFromPDBBlock(block, sanitize=sanitize, removeHs=False))
        if mol is None:
            yield ctx.error(index, name, f"RDKit cannot read it: {warning}")
            continue
        sanitized = warning is None
        if sanitized:
            mol, warning = _pdb_bond_orders(mol)
        yield _from_rdkit(ctx, index, name, mol, sanitized=sanitized, warning=warning)


# PQR and XYZR ------------------------------------------------------------------------

def _without_end(line: str) -> str:
    """A line of _lines without its end: CR and LF occur nowhere else in it."""
    return line.rstrip("\r\n")


def _read_pqr(ctx: _Context, lines: list) -> Iterator[Record]:
    """The records of a PQR file, its lines (_lines) read by the engine's rule
    (pqr_atom, that of surfalign-engine: whitespace fields cross-checked with the PDB
    columns); the elements, from the atom names, by the engine's rule too."""
    if not _has_atoms(lines):
        yield ctx.error(None, None, "not a PQR file: no ATOM or HETATM records")
        return
    models = _numbered_models(lines)
    for index, numbered in enumerate(models):
        name = _pdb_title([line for _, line in numbered]) or \
            ctx.default_name(index, one_record=len(models) == 1)
        atoms = []
        for number, line in numbered:
            try:
                atom = _engine.pqr_atom(_without_end(line))
            except ValueError as e:
                atoms = None
                yield ctx.error(index, name, f"line {number}: {e}")
                break
            if atom is not None:
                atoms.append(atom)
        if atoms is None:
            continue
        # the engine's rule, shared with surfalign-engine's PQR reader ("NA" is sodium)
        elements = tuple(_engine.element_from_atom_name(a.name) for a in atoms)
        xyz = np.array([a.xyz for a in atoms], dtype=np.float64).reshape(-1, 3)
        charges = np.array([a.charge for a in atoms], dtype=np.float64)
        radii = np.array([a.radius for a in atoms], dtype=np.float64)
        yield _from_arrays(ctx, index, name, xyz, radii, elements, charges)


def _read_xyzr(ctx: _Context, lines: list) -> Iterator[Record]:
    """The one record of an XYZR file, its lines (_lines) read by the engine's rule
    (xyzr_atom, that of surfalign-engine)."""
    name = ctx.default_name(0, one_record=True)
    rows = []
    for number, line in enumerate(lines, 1):
        try:
            atom = _engine.xyzr_atom(_without_end(line))
        except ValueError as e:
            yield ctx.error(0, name, f"line {number}: {e}")
            return
        if atom is not None:
            rows.append((*atom.xyz, atom.radius))
    xyz = np.array([r[:3] for r in rows], dtype=np.float64).reshape(-1, 3)
    radii = np.array([r[3] for r in rows], dtype=np.float64)
    yield _from_arrays(ctx, 0, name, xyz, radii, ("X",) * len(rows), None)


# SMILES ------------------------------------------------------------------------------

def _cxsmiles_extension(smiles: str, rest: str, mol):
    """(the SMILES with its CXSMILES extension, the rest, its molecule) when the text
    after a SMILES starts with one (ChEMBL's enhanced stereo "|&1:3|", atom labels),
    else None: the |...| is the SMILES' own only when RDKit reads it and it tells RDKit
    something (the molecule differs from the bare SMILES'); otherwise it begins the
    name ("CCO |ethanol| extra", "CCCl |x|"), kept whole."""
    if mol is None or not (rest.startswith("|") and "|" in rest[1:]):
        return None
    end = rest.index("|", 1) + 1
    extended = f"{smiles} {rest[:end]}"
    with_fields = Chem.MolFromSmiles(extended)
    if with_fields is None or Chem.MolToCXSmiles(with_fields) == Chem.MolToCXSmiles(mol):
        return None
    return extended, rest[end:], with_fields


def _smiles_header(word: str) -> bool:
    """Whether the first word of a line before a SMILES file's first record is a column
    header: "smiles", or a name with it ("canonical_smiles" of ChEMBL, "SMILES_std"),
    which no SMILES string can be ('m' is no element outside []), or "smi"; a
    comma-separated header ("smiles,name", "smi;id") is one word, whose first column
    says it."""
    word = word.lower()
    return "smiles" in word or re.split(r"[,;]", word, 1)[0] == "smi"


def _smiles_lines(lines) -> Iterator[tuple]:
    """(SMILES, the rest of the line, the header's column names after the SMILES, the
    separator of its columns) of each record of a SMILES file: blank lines, # comments
    and a column header before the first record are none. The names are a header's
    (SMILES, ID, MW, pIC50: a table export), () without one. Its columns are told apart
    by tabs, or, in a header of more than two columns and no tab, by whitespace (the
    separator None); a name may otherwise hold spaces. The one rule of what a record
    is, for reading (_read_smiles) and counting (count_records)."""
    started, columns, separator = False, (), "\t"
    for line in lines:
        if not line.strip() or line.lstrip().startswith("#"):
            continue
        tokens = line.split(None, 1)
        if not started and _smiles_header(tokens[0]):
            header = line.strip()
            separator = "\t" if "\t" in header or len(header.split()) <= 2 else None
            columns = tuple(c.strip() for c in header.split(separator)[1:])
            continue
        started = True
        yield tokens[0], tokens[1].lstrip() if len(tokens) > 1 else "", columns, separator


def _separator_problem(smiles: str) -> Optional[str]:
    """Why a SMILES RDKit cannot read is, it seems, a line of a comma- or
    semicolon-separated table ("CCO,ethanol", the columns of a CSV export), or None:
    what comes before its first ',' or ';' (which no SMILES holds) reads as SMILES. A
    .smi file separates its columns by whitespace, and a CSV file is not read as one:
    the message says what to change, where RDKit's would only repeat the line."""
    cuts = [smiles.find(c) for c in ",;" if c in smiles]
    cut = min(cuts, default=-1)
    if cut <= 0:
        return None
    with rdkit_messages():
        mol = Chem.MolFromSmiles(smiles[:cut])
    if mol is None or not mol.GetNumAtoms():
        return None
    return (f"a .smi file separates the SMILES from its name by a space or tab, not "
            f"'{smiles[cut]}'")


def _read_smiles(ctx: _Context, lines) -> Iterator[Record]:
    index = 0
    for smiles, rest, columns, separator in _smiles_lines(lines):
        with rdkit_messages() as log:
            mol = Chem.MolFromSmiles(smiles)
            extended = _cxsmiles_extension(smiles, rest, mol)
        if extended is not None:
            smiles, rest, mol = extended
        # the rest of the line names it (a name may hold spaces), up to a tab: a tab
        # separates the columns of a table export (ID, properties), never a name's words
        name = rest.split(separator, 1)[0].strip() if rest.strip() else ""
        name = name or ctx.default_name(index)
        if mol is None:
            why = _separator_problem(smiles) or _header_problem(index, rest) or \
                log.first("invalid")
            yield ctx.error(index, name, f"RDKit cannot read SMILES '{smiles}': {why}")
        else:
            mol.SetProp("_Name", name)
            record = _from_rdkit(ctx, index, name, mol, needs_embedding=True)
            if isinstance(record, Molecule) and record.mol is not None:
                _set_columns(record.mol, columns, rest, separator)
            yield record
        index += 1
    if index == 0:
        yield ctx.error(None, None, "no SMILES in the file")


def _header_problem(index: int, rest: str) -> Optional[str]:
    """Why a first line that fails as SMILES is, it seems, a header whose SMILES column
    is not the first (ID, SMILES, ...), or None."""
    if index == 0 and any(_smiles_header(word) for word in rest.split()):
        return ("a header with the SMILES column not first: a .smi file gives each SMILES "
                "first, then its name")
    return None


def _set_columns(mol: Chem.Mol, columns: tuple, rest: str, separator) -> None:
    """A table's columns after the name (a vendor's MW, an assay's pIC50) as SD
    properties of the record, named by the header, as an SDF record carries its own:
    its hits keep them. Set on the record as built (a salt's largest fragment is a new
    Mol)."""
    for column, value in zip(columns[1:], rest.split(separator)[1:]):
        if column and column != "_Name" and value.strip():
            mol.SetProp(column, value.strip())


# RDKit Mol -> Molecule ---------------------------------------------------------------

def largest_fragment(mol: Chem.Mol) -> Tuple[Chem.Mol, Optional[str]]:
    """The fragment of most heavy atoms (the first of equals) of a molecule to embed (a
    SMILES record, or a record's generated conformers), and a note naming what was left
    out, or (mol, None) for one fragment. A salt or a solvate in a library is the
    compound with its counter-ion, which a shape screen compares without (salts
    stripped, as a library is usually prepared): refusing the record would drop the
    compound, embedding it whole would pile the ions on it (ETKDG places each fragment
    about the origin)."""
    frags = Chem.GetMolFrags(mol, asMols=True, sanitizeFrags=False)
    if len(frags) < 2:
        return mol, None

    def heavy(m):
        return sum(a.GetAtomicNum() > 1 for a in m.GetAtoms())

    keep = max(range(len(frags)), key=lambda i: (heavy(frags[i]), -i))
    dropped = ", ".join(Chem.MolToSmiles(f) for i, f in enumerate(frags) if i != keep)
    return frags[keep], (f"kept the largest of {len(frags)} fragments "
                         f"({counted(heavy(frags[keep]), 'heavy atom')}); left out: {dropped}")


def embed_conformers(molh: Chem.Mol, k: int, log: Optional[RDKitMessages] = None, *,
                     seed: int = EMBED_SEED, prune_rmsd: float = 0.0,
                     threads: int = 1) -> Tuple[List[int], bool]:
    """Up to k seeded ETKDGv3 conformers of a molecule with its hydrogens: the one
    embedding rule of the SMILES reader and of conformer generation. A failed embedding
    is tried again from random coordinates; both tries share EMBED_TIMEOUT. log: the
    RDKit messages being collected, to see a Ctrl-C RDKit caught (interruptible).
    threads: RDKit's embedding threads (the conformers are the same for any number).
    Returns (RDKit conformer ids, none when ETKDG could not embed it; whether the time
    bound was reached)."""
    params = AllChem.ETKDGv3()
    params.randomSeed = seed
    params.pruneRmsThresh = prune_rmsd
    params.numThreads = max(1, int(threads))
    started = time.monotonic()
    ids: List[int] = []
    for random_coords in (False, True):
        left = EMBED_TIMEOUT - (time.monotonic() - started)
        if left <= 0:
            break
        params.useRandomCoords = random_coords
        if hasattr(params, "timeout"):      # RDKit releases that have the bound
            params.timeout = max(1, int(math.ceil(left)))
        with interruptible(log) if log is not None else contextlib.nullcontext():
            # a try stopped by the bound gives the id -1
            ids = [i for i in AllChem.EmbedMultipleConfs(molh, numConfs=k, params=params)
                   if i >= 0]
        if ids:
            break
    return ids, time.monotonic() - started >= EMBED_TIMEOUT


# Force-field relaxation of generated conformers: at most this many iterations per
# conformer (RDKit's default): a relaxation of ETKDG's strain, not a search for the
# nearest minimum (many drug-sized molecules are not fully converged by then).
MINIMIZE_MAX_ITERS = 200


def minimize_conformers(molh: Chem.Mol, threads: int = 1,
                        max_iters: int = MINIMIZE_MAX_ITERS, *, variant: str = "MMFF94s",
                        coulomb: bool = False) -> str:
    """Relaxes every conformer of a molecule with its hydrogens in place, with MMFF94s
    (variant) where it has parameters for every atom, else UFF, else not at all;
    returns which ("MMFF94s", "UFF" or "none"). ETKDG satisfies distance bounds and
    torsion preferences but leaves bond angles, ring puckers and hydrogen positions a
    little strained; the surface is built from every atom with its hydrogens, so those
    reach the surface directly. Without the Coulomb term by default (coulomb=False), as
    OMEGA's default field (MMFF94s without it) relaxes: in vacuum it folds polar and
    charged groups onto each other (intramolecular hydrogen bonds and salt bridges a
    solvent would break). UFF, as RDKit sets it up, has no Coulomb term. Used by
    surfalign.conformers.generate_conformers(minimize=True), an experiment's option
    (see there why it is not the default). threads: RDKit's optimisation threads (the
    result is the same for any number)."""
    threads = max(1, int(threads))
    if AllChem.MMFFHasAllMoleculeParams(molh):
        props = AllChem.MMFFGetMoleculeProperties(molh, mmffVariant=variant)
        props.SetMMFFEleTerm(bool(coulomb))
        field = AllChem.MMFFGetMoleculeForceField(molh, props)
        AllChem.OptimizeMoleculeConfs(molh, field, numThreads=threads, maxIters=max_iters)
        return variant
    if AllChem.UFFHasAllMoleculeParams(molh):
        AllChem.UFFOptimizeMoleculeConfs(molh, numThreads=threads, maxIters=max_iters)
        return "UFF"
    return "none"


def _embed(mol: Chem.Mol, keep_added_hydrogens: bool, log: Optional[RDKitMessages] = None):
    """ETKDG conformer, built with hydrogens (needed for a sensible geometry); those it
    added are removed again when the user asked for the molecule as it is. Returns
    (mol, number of hydrogens added) or (None, 0)."""
    n = mol.GetNumAtoms()
    molh = Chem.AddHs(mol)
    if not embed_conformers(molh, 1, log)[0]:
        return None, 0
    if keep_added_hydrogens:
        return molh, molh.GetNumAtoms() - n
    return drop_added_hydrogens(molh, n), 0


def drop_added_hydrogens(molh: Chem.Mol, n: int) -> Chem.Mol:
    """molh without the atoms Chem.AddHs appended after the first n (all conformers
    kept): the hydrogens an embedding needed but the molecule as given did not have."""
    if molh.GetNumAtoms() <= n:
        return molh
    editable = Chem.RWMol(molh)
    for idx in range(molh.GetNumAtoms() - 1, n - 1, -1):   # AddHs appends at the end
        editable.RemoveAtom(idx)
    return editable.GetMol()


# Said of a PDB record that gives no bond orders (no CONECT records, or none that repeat
# a multiple bond, so every bond is read as single: an aromatic ring as cyclohexane, C=O
# as C-OH), on stderr and in its poses' surfalign_note field; the rest of the note says
# what was made of it (_pdb_bond_orders).
PDB_WITHOUT_BOND_ORDERS = "the PDB file gives no bond orders (every bond read as single)"
# The private property of a read RDKit Mol that views.sd_record writes as its pose's
# surfalign_note: a note on the chemistry the record was read with. Private, so that
# it goes with the Mol (mol_state keeps it) but is no SD property of the input's.
CHEMISTRY_NOTE = "_surfalign_chemistry_note"


def _pdb_bond_orders(mol: Chem.Mol) -> tuple:
    """(mol, note or None) of a sanitised PDB record: a record whose bonds all read as
    single gives no bond orders. With its hydrogens they follow from the valences:
    where the single bonds and hydrogens as read fill every atom's valence (ethanol),
    they are the molecule's, and nothing is said; where they leave atoms short (RDKit
    gives those implicit hydrogens: benzene as cyclohexane), RDKit's
    DetermineBondOrders (the valence rules of Kim & Kim 2015, xyz2mol) assigns them,
    given the net charge of the file's charge columns, and where it finds none
    (hydrogens missing, a charge the file does not give) the bonds stay single.
    Without hydrogens the record keeps its heavy atoms (_add_hydrogens adds none): the
    hydrogens of its valences as read would saturate every ring and double bond. The
    one rule of PDB bond orders; standard residues, which RDKit knows, and CONECT
    records that repeat a multiple bond give them."""
    if mol.GetNumBonds() == 0 or any(b.GetBondType() != Chem.BondType.SINGLE
                                     for b in mol.GetBonds()):
        return mol, None
    hydrogens = any(a.GetAtomicNum() == 1 for a in mol.GetAtoms())
    if hydrogens and not any(a.GetNumImplicitHs() or a.GetNumRadicalElectrons()
                             for a in mol.GetAtoms()):
        return mol, None
    if not hydrogens:
        note = (f"{PDB_WITHOUT_BOND_ORDERS}, so no hydrogens were added: RDKit would "
                "saturate every ring and double bond; give an SDF or MOL2, or a PDB with "
                "its hydrogens")
    else:
        from rdkit.Chem import rdDetermineBonds
        charge = sum(a.GetFormalCharge() for a in mol.GetAtoms())
        perceived = Chem.Mol(mol)
        try:
            with rdkit_messages():
                rdDetermineBonds.DetermineBondOrders(perceived, charge=charge)
        except (ValueError, RuntimeError):
            perceived = None
        if perceived is not None and not any(a.GetNumRadicalElectrons()
                                             for a in perceived.GetAtoms()):
            # the stereocentres RDKit saw in the all-single reading (a C-OH that is C=O)
            # are taken again from the coordinates, of the molecule perceived
            Chem.AssignStereochemistryFrom3D(perceived, replaceExistingTags=True)
            mol = perceived
            note = (f"{PDB_WITHOUT_BOND_ORDERS}: they were assigned from its hydrogens "
                    f"and net charge {charge} by RDKit's DetermineBondOrders; give an SDF "
                    "or MOL2 to be sure of them")
        else:
            note = (f"{PDB_WITHOUT_BOND_ORDERS}, and RDKit's DetermineBondOrders finds none "
                    f"that fit its hydrogens and net charge {charge} (hydrogens missing?): "
                    "its bonds stay single; give an SDF or MOL2, or a PDB with CONECT "
                    "records")
    mol.SetProp(CHEMISTRY_NOTE, note)
    return mol, note


def _add_hydrogens(ctx: _Context, mol: Chem.Mol) -> tuple:
    """(mol with its missing hydrogens, how many were added)."""
    if ctx.fmt == "pdb":
        # A PDB file that has any hydrogens is taken as protonated. One without them
        # that gives no bond orders keeps its heavy atoms, as _pdb_bond_orders says.
        if any(a.GetAtomicNum() == 1 for a in mol.GetAtoms()) or \
                mol.HasProp(CHEMISTRY_NOTE):
            return mol, 0
    n = mol.GetNumAtoms()
    molh = Chem.AddHs(mol, addCoords=True)
    return molh, molh.GetNumAtoms() - n


def _from_rdkit(ctx: _Context, index: int, name: str, mol: Chem.Mol, *,
                charges: Optional[np.ndarray] = None, sanitized: bool = True,
                warning: Optional[str] = None, needs_embedding: bool = False) -> Record:
    if mol.GetNumAtoms() == 0:
        return ctx.error(index, name, "no atoms")
    dummies = [a.GetIdx() + 1 for a in mol.GetAtoms() if a.GetAtomicNum() == 0]
    if dummies:
        return ctx.error(index, name, f"dummy atom (*) at atom {dummies[0]}: it has no "
                                      "van der Waals radius")
    flat = no_coordinates = False
    if not needs_embedding:
        if mol.GetNumConformers() == 0:
            flat = no_coordinates = True
        else:
            # A molfile's header says 2D or 3D (RDKit's Is3D, as an RDKit Mol's own
            # conformer does): a 3D record that lies in the plane z = 0 (water, any
            # molecule of 2-3 atoms, a ring placed flat by its writer) is no drawing.
            # MOL2 and PDB say nothing, so there all z = 0 means a drawing.
            conformer = mol.GetConformer()
            z = conformer.GetPositions()[:, 2]
            flat = (mol.GetNumAtoms() > 1 and bool(np.all(z == 0.0))
                    and not (ctx.fmt in ("sdf", "rdkit") and conformer.Is3D()))
    if ctx.skip is not None:
        # the formula the record would have once read (a SMILES salt stripped), by which
        # conformer_groups tells its molecule's other records from another molecule's
        kept = largest_fragment(mol)[0] if needs_embedding or (flat and ctx.embed) else mol
        skipped = SkippedRecord(ctx.source, index, name,
                                heavy_formula(a.GetSymbol() for a in kept.GetAtoms()),
                                heavy_skeleton(kept))
        if ctx.skip(skipped):
            return skipped
    hydrogens_added, embedded, stripped = 0, False, None
    if needs_embedding or (flat and ctx.embed):
        mol, stripped = largest_fragment(mol)
        # the limit before ETKDG, not after: embedding costs more than cubically in the
        # atoms, so a SMILES far over the limit would be embedded at length only to be
        # refused for its size
        too_many = _atom_limit(mol.GetNumAtoms() + (sum(a.GetTotalNumHs() for a in
                                                        mol.GetAtoms()) if ctx.add_hs else 0),
                               ctx.max_atoms, ctx.front_end)
        if too_many:
            return ctx.error(index, name, too_many)
        with rdkit_messages() as log:
            embedded_mol, hydrogens_added = _embed(mol, keep_added_hydrogens=ctx.add_hs,
                                                   log=log)
        if embedded_mol is None:
            return ctx.error(index, name, "ETKDG could not build 3D coordinates "
                                          f"({log.first('embedding failed')})")
        mol, embedded, charges = embedded_mol, True, None
    elif flat:
        what = "no coordinates" if no_coordinates else "2D coordinates (all z = 0)"
        how = option_advice(ctx.front_end, "embed", True)
        if ctx.fmt == "rdkit":      # an RDKit Mol given in Python: no file to read again
            how = f"Molecule.from_rdkit(mol, {how}) or AllChem.EmbedMolecule(mol)"
        return ctx.error(index, name, f"{what}: use {how} to build 3D coordinates with "
                                      "ETKDG")
    elif ctx.add_hs and sanitized:
        # unsanitised records keep what the file has: their valences are not trusted
        with rdkit_messages():
            mol, hydrogens_added = _add_hydrogens(ctx, mol)
        if hydrogens_added:
            charges = None      # the new atoms have no charges from the file
    xyz = np.ascontiguousarray(mol.GetConformer().GetPositions(), dtype=np.float64)
    elements = tuple(a.GetSymbol() for a in mol.GetAtoms())
    radii = []
    for k, element in enumerate(elements):
        r = VDW_RADII.get(element)
        if r is None:
            return ctx.error(index, name, f"no van der Waals radius for element {element} "
                                          f"(atom {k + 1}); give radii in a PQR or XYZR file")
        radii.append(r)
    result = _from_arrays(ctx, index, name, xyz, np.array(radii), elements, charges)
    if isinstance(result, Molecule):
        mol.SetProp("_Name", name)
        result.mol = mol
        result.hydrogens_added = hydrogens_added
        result.embedded = embedded
        result.warnings = tuple(w for w in (warning, stripped) if w)
    return result


def _from_arrays(ctx: _Context, index: int, name: str, xyz: np.ndarray, radii: np.ndarray,
                 elements: tuple, charges: Optional[np.ndarray]) -> Record:
    if len(xyz) == 0:
        return ctx.error(index, name, "no atoms")
    xyz = np.ascontiguousarray(xyz, dtype=np.float64)
    problem = _engine.atoms_problem(xyz, list(elements))    # surfalign-engine's rule too
    if problem is not None:
        return ctx.error(index, name, problem.message)
    return Molecule(name=name, source=ctx.source, index=index, xyz=xyz,
                    radii=np.ascontiguousarray(radii, dtype=np.float64),
                    elements=tuple(elements), charges=charges)


# Formats read a record at a time from the file's lines, and those read whole.
_LINE_READERS = {
    "sdf": _read_sdf,
    "mol2": _read_mol2,
    "smiles": _read_smiles,
}
_READERS = {
    "pdb": _read_pdb,
    "pqr": _read_pqr,
    "xyzr": _read_xyzr,
}
# How a format read a record at a time splits its lines into records, one item a
# record: by the rule it is read by, the records counted (count_records) are those read.
_SPLITTERS = {
    "sdf": _split_sdf,
    "mol2": _split_mol2,
    "smiles": _smiles_lines,
}
# The same of a format read whole, split from its list of lines.
_WHOLE_SPLITTERS = {
    "pdb": _pdb_records,
}
