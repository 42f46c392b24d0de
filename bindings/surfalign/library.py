"""The prepared library (LIB.surf): every conformer of a molecule library prepared
once, stored with its molecule, for screens that only align.

Format (HDF5, written with h5py; FORMAT_VERSION = 1). HDF5 because a library is
written over hours and read in slices: its datasets grow by appending rows (chunked,
resizable) and are flushed to disk after every chunk of molecules, a reader takes any
range of rows without reading the rest, the whole library is one self-describing file
any HDF5 tool opens (h5dump, HDFView, h5py, pandas), and HDF5 and h5py are long-lived
and well kept. (Parquet would need a new file per appended row group, and reading one
row group still decodes whole columns.)

    /                    attributes: format = "surfalign-library", format_version,
                         surfalign_version (of the run that created the file),
                         fingerprint (the preparation options' fingerprint, with the
                         engine's version: every row has it), options (JSON: the
                         preparation options), conformers (K of --conformers, 0: the
                         records' own), created (UTC, ISO 8601), sources_read
                         (JSON: per source a run began reading, true once a run
                         read it to its end; absent in libraries written before it)
    /conformers/         one row per prepared conformer, molecules whole and in
                         input order (the conformers of one molecule are consecutive):
      name               str     molecule name
      source             str     the input file as given
      index              int64   0-based record index of the conformer in its source
                                 (for generated conformers: of the record they came from)
      molecule           int64   0-based record index of the molecule's first record
      conformer          int32   the conformer's number within its molecule, from 0
      molblock           str     MDL mol block of the conformer (hydrogens included):
                                 the molecule a hit is written from
      state              uint8[] the engine's PreparedSurface state (its pickled form,
                                 `PreparedSurface.__getstate__`: points, normals,
                                 classes, fields, atoms; no mesh), opaque bytes that
                                 the same surfalign version reads back
      n_points           int32   surface points (for a look without the engine)
      seconds            float32 preparation wall time, perception included
      checksum           uint32  CRC-32 of molblock, state and properties
                                 (row_checksum), checked when a row's surface is
                                 restored; absent in libraries written before it (they
                                 read, unchecked)
      properties         str     the record's SD properties, a JSON object of name to
                                 text in the record's order ("" when it has none), which
                                 a hit carries as its input's; absent in libraries
                                 written before it (their hits carry none)
    /errors/             one row per record that could not be prepared (so a resumed
                         run does not try it again): source, index, name, message
    /meta/committed      int64[2]: rows of /conformers and /errors that are complete

Rows past `committed` (a run killed while writing a chunk) are ignored and dropped by
the next run that appends, which then continues after the last committed molecule: a
record whose (source, index) is in the file, as a conformer or an error, is not prepared
again. The file format version is checked on opening; another version is refused with
a clear error, as is a fingerprint other than the one a run prepares with.
"""

from __future__ import annotations

import contextlib
import datetime
import json
import os
import re
import zlib
from dataclasses import dataclass
from typing import Iterator, List, Optional

import numpy as np

from .chem import DEFAULT_MAX_ATOMS
from .files import check_ending, refuse_repeated, same_file

FORMAT = "surfalign-library"
FORMAT_VERSION = 1      # the layout; the state bytes carry their own (docs/library.md)
SUFFIXES = (".surf",)
# Molecules prepared (or screened, a task on a cluster) and written at a time: a resumed
# run loses at most one chunk, and a chunk's surfaces are all a screen holds in memory.
DEFAULT_CHUNK = 64
_CONFORMER_FIELDS = ("name", "source", "index", "molecule", "conformer", "molblock",
                     "state", "n_points", "seconds")
_ERROR_FIELDS = ("source", "index", "name", "message")
# Columns written since they were added; a library written before has none of one and
# still reads (the layout is the same otherwise, so the format version stays). Either
# may be shorter than the rows (an older build appended some): rows past its end have
# none, and none is written after them, so a value is always its own row's.
_CHECKSUM = "checksum"
_PROPERTIES = "properties"
_OPTIONAL_FIELDS = (_CHECKSUM, _PROPERTIES)
# The root attribute that says how far each source was read (Library.sources_read); a
# library written before it has none and claims nothing (old readers pass over it, so
# the format version stays).
_SOURCES_READ = "sources_read"


def row_checksum(molblock: str, state: bytes, properties: str = "") -> int:
    """CRC-32 of a row's mol block (UTF-8), state and SD properties (UTF-8): what a hit
    is written from and what it is aligned by. A row without properties has the
    checksum of its mol block and state alone, as rows had before the column. HDF5's
    own checksums cannot cover them: variable-length data lives in the file's heap,
    outside the chunks its filters see."""
    crc = zlib.crc32(state, zlib.crc32(molblock.encode("utf-8")))
    return zlib.crc32(properties.encode("utf-8"), crc) & 0xFFFFFFFF


def properties_text(mol) -> str:
    """The SD properties of a record's RDKit Mol (not RDKit's private or computed ones)
    as a library stores them: a JSON object of name to text in the record's order, ""
    when it has none. JSON spells a NUL as \\u0000, which HDF5 would end the text at."""
    if mol is None:
        return ""
    items = {name: mol.GetProp(name) for name in mol.GetPropNames()}
    return json.dumps(items, ensure_ascii=False) if items else ""


class ChecksumMismatch(ValueError):
    """A row whose mol block or state is not what was written."""


class LibraryError(ValueError):
    """A library file that cannot be used; the message names the file and says why."""


class LibraryLocked(LibraryError):
    """A library another process has open for writing: neither to continue nor to
    replace (--overwrite would unlink the file that process writes)."""


class DamagedRows(LibraryError):
    """Rows of a library that cannot be read (the file damaged there after it was
    written); `reason` is the message without the file's name. The rows after them may
    well read: a screen reports these and goes on."""

    def __init__(self, path: str, reason: str):
        super().__init__(f"{path}: {reason}")
        self.reason = reason


def _h5py():
    try:
        import h5py
    except ImportError:                     # pragma: no cover - a dependency
        raise LibraryError("reading and writing .surf libraries needs h5py "
                           "(pip install h5py)") from None
    return h5py


def is_library(path: str) -> bool:
    """Whether a path names a prepared library by its ending (.surf)."""
    return os.fspath(path).lower().endswith(SUFFIXES)


@dataclass
class LibraryRow:
    """One stored conformer."""

    name: str
    source: str
    index: int
    molecule: int
    conformer: int
    molblock: str
    state: bytes
    n_points: int
    seconds: float
    checksum: Optional[int] = None  # row_checksum as written; None: an older library
    properties: str = ""            # properties_text of its record ("": none stored)
    library: str = ""               # the .surf it was read from ("": made, not read)

    def __repr__(self) -> str:      # not its mol block and state bytes
        from .chem import record_where
        return (f"LibraryRow({self.name!r}, conformer {self.conformer}, "
                f"{record_where(self.source, self.index)}, {self.n_points} points)")

    def _in_library(self) -> str:
        # a row's errors name its record (source and index, the scores' key) and the
        # library it is stored in: of several, the one damaged
        return f"the library {self.library}" if self.library else "the library"

    def verify(self) -> None:
        """Raises ChecksumMismatch when the row's mol block or state was damaged after
        it was written (a damaged byte can make a state that restores, and a wrong pose);
        a row without a checksum (an older library) passes."""
        if self.checksum is not None and \
                row_checksum(self.molblock, self.state, self.properties) != self.checksum:
            raise ChecksumMismatch("its checksum does not match its mol block and state")

    def surface(self):
        """The engine's PreparedSurface of this conformer, restored from its state
        (verify() first)."""
        from . import _engine
        self.verify()
        surface = _engine.PreparedSurface.__new__(_engine.PreparedSurface)
        surface.__setstate__(self.state)
        return surface

    def damaged(self, e: Exception):
        """The RecordError of this row when its prepared surface does not restore (the
        file damaged after it was written: the state's own checks refuse it)."""
        from .chem import RecordError, one_line
        return RecordError(self.source, self.index, self.name,
                           f"conformer {self.conformer}: its prepared surface in "
                           f"{self._in_library()} does not read back ({one_line(e)}): the "
                           "library is damaged; "
                           "copy it again or prepare it again")

    def record(self):
        """(Molecule, RDKit Mol) of this conformer, read from its mol block as it is
        (its hydrogens included; unsanitised when RDKit cannot sanitise it), named as
        the row names it, with its record's SD properties. Raises InputError naming the
        row's record."""
        from rdkit import Chem
        from .chem import InputError, Molecule, RecordError, molfile_with_fallback
        mol, _ = molfile_with_fallback(
            lambda sanitize: Chem.MolFromMolBlock(self.molblock, sanitize=sanitize,
                                                  removeHs=False))
        if mol is None:
            raise InputError(RecordError(self.source, self.index, self.name,
                                         f"its mol block in {self._in_library()} does "
                                         "not read back"))
        for key, value in self.property_items():
            mol.SetProp(key, value)
        try:
            molecule = Molecule.from_rdkit(mol, self.name, add_hs=False)
        except InputError as e:     # said of the row's record, not of "<rdkit>"
            raise InputError(RecordError(self.source, self.index, self.name,
                                         e.error.message)) from None
        molecule.source, molecule.index = self.source, self.index
        return molecule, mol

    def property_items(self) -> list:
        """The record's SD properties, (name, text) in its order; [] when none are
        stored. Text that is no JSON object (a row damaged after it was written) is
        the record's error, as a mol block that does not read back is."""
        if not self.properties:
            return []
        try:
            items = json.loads(self.properties)
            if isinstance(items, dict) and all(isinstance(v, str) for v in items.values()):
                return list(items.items())
        except ValueError:
            pass
        from .chem import InputError, RecordError
        raise InputError(RecordError(self.source, self.index, self.name,
                                     f"its SD properties in {self._in_library()} do not "
                                     "read back"))

    def prepared(self, parameters: dict):
        """The PreparedMolecule of this conformer (no perception, no preparation)."""
        from .align import PreparedMolecule
        molecule, mol = self.record()
        surface = self.surface()
        return PreparedMolecule(molecule=molecule, prepared=surface, atoms=None,
                                parameters=parameters,
                                seconds={"perception": 0.0, **surface.seconds},
                                source_mol=mol, conf_id=-1)


def _str_dtype(h5py):
    return h5py.string_dtype("utf-8")


def _read_strings(values) -> list:
    return [v.decode("utf-8") if isinstance(v, bytes) else str(v) for v in values]


class Library:
    """A prepared library opened for reading (or, through LibraryWriter, appending).

        with Library("lib.surf") as lib:
            print(len(lib), lib.n_molecules(), lib.fingerprint)  # conformers, molecules
            for rows in lib.chunks(256):       # lists of LibraryRow, molecules whole
                ...
            for row in lib:                    # or one LibraryRow (conformer) at a time
                mol = row.record()[1]          # its RDKit Mol, SD properties and all
    """

    def __init__(self, path: str, mode: str = "r"):
        h5py = _h5py()
        self.path = os.fspath(path)
        try:
            self._file = h5py.File(self.path, mode)
        except FileNotFoundError:
            raise LibraryError(f"{self.path}: no such file") from None
        except OSError as e:
            reason = _h5_reason(e)
            if isinstance(e, BlockingIOError) or "unable to lock" in str(e).lower():
                # HDF5 locks a file open: another process has it, reading or writing
                # (the lock does not tell which; the reason h5py gives stops before it
                # says so)
                raise LibraryLocked(f"{self.path}: cannot open it: another process has "
                                    "it open (a `surfalign prepare` or `screen` still "
                                    "running?); wait for it to end") from None
            if isinstance(e, PermissionError):      # the file may well be a library
                raise LibraryError(f"{self.path}: cannot open ({reason})") from None
            truncated = re.search(r"truncated file: eof = (\d+).*stored_eof = (\d+)", str(e))
            if truncated:       # an HDF5 file whose end is missing: not a wrong file
                have, want = truncated.groups()
                raise LibraryError(f"{self.path}: truncated: the file ends at byte {have} "
                                   f"of its {want} (a copy or transfer cut short?); copy "
                                   "it again or prepare it again") from None
            raise LibraryError(f"{self.path}: not a surfalign library (not an HDF5 file: "
                               f"{reason})") from None
        try:
            with self._reading():
                self._check()
        except BaseException:
            self._file.close()
            raise

    @contextlib.contextmanager
    def _reading(self):
        """Turns what h5py raises for a file damaged in its structure (OSError, and
        RuntimeError or KeyError for a damaged link or object header) into a
        LibraryError naming the file: bad input, not a bug."""
        try:
            yield
        except (OSError, RuntimeError, KeyError, UnicodeDecodeError) as e:
            reason = _h5_reason(e) if isinstance(e, OSError) else str(e).strip("'\"")
            raise self._damaged(f"HDF5 cannot read it ({reason})") from None

    def _damaged(self, what: str) -> LibraryError:
        """The one message of a library damaged as a whole (its structure, attributes
        or committed counts), `what` saying what is wrong."""
        return LibraryError(f"{self.path}: not a readable surfalign library: {what} (the "
                            "file is damaged; copy it again, or prepare it again from its "
                            "molecule files)")

    def _whole_number(self, name: str, default: int) -> int:
        value = self._file.attrs.get(name, default)
        if isinstance(value, (int, np.integer)) and not isinstance(value, (bool, np.bool_)):
            return int(value)
        raise self._damaged(f"its {name} attribute is {value!r}, not a whole number")

    def _check(self) -> None:
        attrs = self._file.attrs
        if attrs.get("format") != FORMAT:
            raise LibraryError(f"{self.path}: not a surfalign library (an HDF5 file "
                               f"without format = '{FORMAT}')")
        version = self._whole_number("format_version", -1)
        if version != FORMAT_VERSION:
            # not from the file itself: `prepare OLD.surf` reads it with this reader too
            raise LibraryError(
                f"{self.path}: library format version {version}, this surfalign "
                f"({_package_version()}) reads version {FORMAT_VERSION}: prepare the "
                "library again from its molecule files (surfalign prepare FILES -o NEW.surf)")
        for group, fields in (("conformers", _CONFORMER_FIELDS), ("errors", _ERROR_FIELDS)):
            missing = [f for f in fields if f"{group}/{f}" not in self._file]
            if missing:
                raise LibraryError(f"{self.path}: damaged library: no {group}/{missing[0]}")
        # checked once here, so that what reads them later (every front end) can trust
        # them: damage is said here, naming the file, not as an error of whatever reads
        committed = self._file.get("meta/committed")
        if committed is None:
            raise self._damaged("it has no meta/committed (its committed row counts)")
        if committed.shape != (2,) or committed.dtype.kind not in "iu":
            raise self._damaged(f"its meta/committed is {committed.dtype} of shape "
                                f"{committed.shape}, not 2 whole numbers")
        try:
            options = json.loads(attrs["options"])
        except KeyError:
            raise self._damaged("it has no options attribute") from None
        except (TypeError, ValueError) as e:    # not text, or not JSON
            raise self._damaged(f"its options attribute is no JSON ({e})") from None
        if not isinstance(options, dict):
            raise self._damaged(f"its options attribute is {options!r}, not a JSON object")
        self._options = options
        if not isinstance(attrs.get("fingerprint"), str):
            raise self._damaged("it has no fingerprint attribute (text)")
        if self._whole_number("conformers", 0) < 0:
            raise self._damaged(f"its conformers attribute is {attrs['conformers']}, "
                                "less than 0")
        self._rows = self._row_counts()
        self._committed()           # counts within the rows

    def _row_counts(self) -> tuple:
        """(conformer rows, error rows) every column of each group holds (the optional
        ones may be shorter): what the committed counts cannot exceed."""
        return tuple(min(self._file[f"{group}/{f}"].shape[0] for f in fields)
                     for group, fields in (("conformers", _CONFORMER_FIELDS),
                                           ("errors", _ERROR_FIELDS)))

    # -- what the file says
    @property
    def fingerprint(self) -> str:
        return str(self._file.attrs["fingerprint"])

    @property
    def options(self) -> dict:
        return dict(self._options)      # read and checked on opening (_check)

    @property
    def conformers(self) -> int:
        return self._whole_number("conformers", 0)

    @property
    def surfalign_version(self) -> str:
        return str(self._file.attrs.get("surfalign_version", ""))

    def sources_read(self) -> dict:
        """Per source a prepare began reading, whether one read it to its end (False: the
        run stopped part way, and the records after those stored were never prepared);
        {} for a library written before this mark (nothing is claimed)."""
        text = self._file.attrs.get(_SOURCES_READ)
        try:
            marks = json.loads(text) if text else {}
        except ValueError:
            return {}
        return marks if isinstance(marks, dict) else {}

    def unfinished(self) -> List[tuple]:
        """(source, records stored: its last stored record's number from 1) of every
        source a prepare stopped reading part way (sources_read), in its order."""
        marks = [s for s, read in self.sources_read().items() if read is False]
        if not marks:
            return []
        last = dict.fromkeys(marks, 0)
        n, m = self._committed()
        for group, count, columns in (("conformers", n, ("index", "molecule")),
                                      ("errors", m, ("index",))):
            if not count:
                continue
            sources = _read_strings(self._file[f"{group}/source"][:count])
            for column in columns:
                for source, index in zip(sources, self._file[f"{group}/{column}"][:count]):
                    if source in last:
                        last[source] = max(last[source], int(index) + 1)
        return list(last.items())

    def _committed(self) -> tuple:
        """(conformer rows, error rows) complete; every read of the rows asks it first,
        so a closed library says so here (h5py's word is a KeyError about an invalid
        identifier)."""
        if not self._file:
            raise LibraryError(f"{self.path}: the library is closed (use it inside its "
                               "`with` block, or open it again)")
        with self._reading():
            n, m = (int(v) for v in self._file["meta/committed"][()])
            if not (0 <= n <= self._rows[0] and 0 <= m <= self._rows[1]):
                self._rows = self._row_counts()     # a writer appended rows since
        if n < 0 or m < 0:
            raise self._damaged(f"its committed row counts [{n}, {m}] are negative")
        if n > self._rows[0] or m > self._rows[1]:
            raise self._damaged(f"its committed row counts [{n}, {m}] exceed its rows "
                                f"({self._rows[0]} conformers, {self._rows[1]} errors)")
        return n, m

    def __len__(self) -> int:
        """Conformers stored (complete rows)."""
        return self._committed()[0]

    @property
    def n_errors(self) -> int:
        return self._committed()[1]

    def sources(self) -> set:
        """The input files its rows were prepared from, as first given (reads the source
        of every row: for a look, not for each chunk of a screen)."""
        n = len(self)
        return set(_read_strings(self._file["conformers/source"][:n])) if n else set()

    def n_molecules(self) -> int:
        n = len(self)
        if not n:
            return 0
        g = self._file["conformers"]
        return int(np.count_nonzero(np.asarray(g["conformer"][:n]) == 0))

    def rows(self, start: int = 0, stop: Optional[int] = None, *,
             states: bool = True) -> List[LibraryRow]:
        """Rows start..stop (complete rows only), read from the file; states=False
        leaves the state bytes (most of a row) unread and empty."""
        n = len(self)
        stop = n if stop is None else min(stop, n)
        if start >= stop:
            return []
        g = self._file["conformers"]
        try:
            cols = {f: g[f][start:stop] for f in _CONFORMER_FIELDS if states or f != "state"}
            # the rows an older build appended to a library with checksums have none
            checksums = list(g[_CHECKSUM][start:stop]) if states and _CHECKSUM in g else []
            names, sources = _read_strings(cols["name"]), _read_strings(cols["source"])
            blocks = _read_strings(cols["molblock"])
            properties = _read_strings(g[_PROPERTIES][start:stop]) if _PROPERTIES in g \
                else []
        except (OSError, UnicodeDecodeError) as e:  # HDF5 cannot decode them, or not UTF-8
            reason = _h5_reason(e) if isinstance(e, OSError) else f"text that is not UTF-8: {e}"
            # not prepared again from itself: those rows would not read then either
            raise DamagedRows(self.path, f"damaged library: conformers {start + 1}-{stop} "
                                         f"cannot be read ({reason}); copy it again or "
                                         "prepare it again from its molecule files") from None
        if not states:
            cols["state"] = [np.zeros(0, np.uint8)] * (stop - start)
        return [LibraryRow(name=names[k], source=sources[k], index=int(cols["index"][k]),
                           molecule=int(cols["molecule"][k]),
                           conformer=int(cols["conformer"][k]), molblock=blocks[k],
                           state=np.asarray(cols["state"][k], dtype=np.uint8).tobytes(),
                           n_points=int(cols["n_points"][k]),
                           seconds=float(cols["seconds"][k]),
                           checksum=int(checksums[k]) if k < len(checksums) else None,
                           properties=properties[k] if k < len(properties) else "",
                           library=self.path)
                for k in range(stop - start)]

    def molecule_bounds(self, size: int) -> Iterator[tuple]:
        """(start, stop) row ranges of about `size` rows each that never split a
        molecule's conformers; reads only the conformer numbers."""
        n = len(self)
        if not n:
            return
        with self._reading():
            first = np.flatnonzero(np.asarray(self._file["conformers/conformer"][:n]) == 0)
        starts = list(first) + [n]
        begin = 0
        for k in range(1, len(starts)):
            if starts[k] - begin >= size or k == len(starts) - 1:
                yield begin, int(starts[k])
                begin = int(starts[k])

    def __iter__(self) -> Iterator[LibraryRow]:
        """Every stored conformer, in order, read a chunk at a time (chunks)."""
        for rows in self.chunks():
            yield from rows

    def chunks(self, size: int = 256) -> Iterator[List[LibraryRow]]:
        """The rows in lists of about `size`, molecules whole; one list at a time is
        read, so a library of any size is never in memory at once."""
        for start, stop in self.molecule_bounds(size):
            yield self.rows(start, stop)

    def check_continuable(self, options: dict, conformers: int,
                          front_end: str = "python") -> None:
        """Raises LibraryError unless a run preparing with these options (preparation
        options by name, the engine's defaults for the rest) and conformers may append
        to the library; its advice in the words of `front_end` (chem.FRONT_ENDS:
        "python" has no --overwrite)."""
        from .chem import option_advice
        afresh = "a new file, or --overwrite" if front_end == "cli" else \
            "another output file, or remove this one"
        stored, fingerprint = self.fingerprint, options_fingerprint(options)
        if stored != fingerprint:
            raise LibraryError(prepared_otherwise(
                self.path, stored, fingerprint, "this run prepares with", options,
                front_end, f"give the same options, {afresh}"))
        self.check_states(front_end)
        if self.conformers != conformers:
            raise LibraryError(
                f"{self.path} holds {_conformer_words(self.conformers)}; this run asks "
                f"for {_conformer_words(conformers)}: give the same "
                f"{option_advice(front_end, 'conformers')}, {afresh}")

    def check_states(self, front_end: str = "python") -> None:
        """Raises LibraryError unless this build reads the library's prepared surfaces:
        the state version changes within a release, where the fingerprint does not, so
        the first row's state is restored (the engine's own check; the rows after it
        were appended by runs of the same fingerprint). The advice, to prepare it again
        with its own options, is in the words of `front_end`."""
        from .chem import one_line
        rows = self.rows(0, 1)
        if not rows:
            return
        try:
            rows[0].surface()
        except ChecksumMismatch:    # a damaged row, which the screen reports as such
            return
        except ValueError as e:
            raise LibraryError(f"{self.path} holds prepared surfaces this surfalign cannot "
                               f"read ({one_line(e)}); prepare its conformers again with "
                               "this surfalign and its options: "
                               f"{prepare_again(self.path, self.options, front_end)}") from None

    def errors(self) -> list:
        from .chem import RecordError
        n = self.n_errors
        if not n:
            return []
        g = self._file["errors"]
        with self._reading():
            src, names, msgs = (_read_strings(g[f][:n]) for f in ("source", "name", "message"))
            idx = g["index"][:n]
        return [RecordError(src[k], int(idx[k]), names[k] or None, msgs[k])
                for k in range(n)]

    def error_groups(self) -> tuple:
        """The stored errors as conformers.conformer_groups groups the records they were
        read with: (errors of stored molecules, by (source, molecule) of their rows;
        ConformerGroup list of the molecules that failed whole, in record order). A
        failed record is told by its place, not by its name alone: it is of the molecule
        whose record (a row's index or first record) it is, or of the one stored before
        it in its file when it bears that one's name (a conformer record that failed,
        after its molecule's); another, even of a name stored elsewhere in the file (a
        series numbering its compounds alike), is a molecule of its own. Records a run
        with --conformers K does not store (a molecule's after its first) leave gaps
        that join nothing. Rows that cannot be read (DamagedRows, said by the screen)
        are told as if they were not stored."""
        from .conformers import ConformerGroup
        errors = self.errors()
        if not errors:
            return {}, []
        # (source, record index) -> ((source, molecule), name) of every stored record
        owner = {}
        g = self._file["conformers"]
        for start, stop in self.molecule_bounds(_READ_ROWS):
            try:
                names, sources = (_read_strings(g[f][start:stop]) for f in ("name", "source"))
                index, molecule = (np.asarray(g[f][start:stop]) for f in ("index", "molecule"))
            except (OSError, UnicodeDecodeError):
                continue
            for k, source in enumerate(sources):
                key = ((source, int(molecule[k])), names[k])
                owner[(source, int(index[k]))] = owner[(source, int(molecule[k]))] = key
        at = {}                         # (source, record index) -> its errors, in order
        for e in errors:
            at.setdefault((e.source, e.index), []).append(e)
        of_molecules, failed = {}, []
        before = {}                     # source -> (owner, name) of the record before
        for place in sorted(set(owner) | set(at)):
            source, index = place
            if place in owner:
                molecule, name = owner[place]
                before[source] = (molecule, name)
                of_molecules.setdefault(molecule, []).extend(at.get(place, ()))
                continue
            for e in at[place]:
                last, name = before.get(source, (None, None))
                if index < 0 or last is None or (e.name or "") != name:
                    group = ConformerGroup(name=e.name or "", source=source, index=index)
                    failed.append(group)
                    last, name = group, group.name
                    before[source] = (last, name)
                if isinstance(last, ConformerGroup):
                    last.errors.append(e)
                else:
                    of_molecules.setdefault(last, []).append(e)
            if index < 0:                # a file's error (no record) continues nothing
                before.pop(source, None)
        return {k: v for k, v in of_molecules.items() if v}, failed

    def done(self) -> set:
        """(source, index) of every record the file holds, as a conformer or an error:
        what a resumed run does not prepare again."""
        out = set()
        n, m = self._committed()
        with self._reading():
            if n:
                g = self._file["conformers"]
                sources = _read_strings(g["source"][:n])
                out.update(zip(sources, (int(v) for v in g["index"][:n])))
                # a molecule's conformers (generated) share its first record's index
                out.update(zip(sources, (int(v) for v in g["molecule"][:n])))
            if m:
                g = self._file["errors"]
                out.update(zip(_read_strings(g["source"][:m]),
                               (int(v) for v in g["index"][:m])))
        return out

    def known_sources(self) -> set:
        """The sources the library knows: those it stores a record of (a conformer or an
        error: the source columns alone are read) and those a run began reading
        (sources_read). What continuing it resumes rather than adds."""
        n, m = self._committed()
        with self._reading():
            stored = {s for group, count in (("conformers", n), ("errors", m)) if count
                      for s in _read_strings(self._file[f"{group}/source"][:count])}
        return stored | set(self.sources_read())

    def __repr__(self) -> str:
        if not self._file:                  # closed: h5py's File is false then
            return f"Library({self.path!r}, closed)"
        from .chem import counted
        return (f"Library({self.path!r}, {counted(self.n_molecules(), 'molecule')}, "
                f"{counted(len(self), 'conformer')}, {counted(self.n_errors, 'error')})")

    def close(self) -> None:
        self._file.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False


def prepare_again(path: str, options: dict, front_end: str = "python") -> str:
    """How a library prepared by another surfalign or with other options is made one of
    this build's with `options` (preparation options; those at the engine's defaults
    need not be said): the one advice of every message that refuses such a library, as
    a command (front_end "cli") or a call ("python") that does it as it reads."""
    from . import _engine
    from .chem import option_advice
    defaults = _engine.prepare_defaults()
    given = [option_advice(front_end, k, v) for k, v in stored_options(options).items()
             if k != "keep_surface" and defaults.get(k) != v]
    if front_end == "cli":
        return " ".join(["surfalign prepare", path, "-o NEW.surf", *given])
    return f"surfalign.prepare_library({', '.join([repr(path), repr('NEW.surf'), *given])})"


def prepared_otherwise(path: str, stored: str, fingerprint: str, whose: str,
                       options: dict, front_end: str = "python", also: str = "") -> str:
    """The message refusing library `path` of fingerprint `stored` where `fingerprint`,
    of preparation options `options`, is wanted (`whose`: "the query's are", "this run
    prepares with"): the parts that differ, then `also` (the caller's own remedies) and
    prepare_again, in the words of `front_end`."""
    was, now = _differing(stored, fingerprint)
    also = f"{also}; or " if also else ""
    return (f"{path} was prepared by another surfalign or with other options ({was}); "
            f"{whose} ({now}): {also}prepare its conformers again with this surfalign "
            f"and these options: {prepare_again(path, options, front_end)}")


def _h5_reason(e: OSError) -> str:
    text = str(e)
    return text.split("(", 1)[0].strip() or text


def _differing(stored: str, fingerprint: str) -> tuple:
    """The parts ("name=value"; the version) of two fingerprints that differ, each
    joined as the fingerprint joins them; the whole fingerprints when they do not pair
    up (other option tables)."""
    a, b = stored.split("; "), fingerprint.split("; ")
    if len(a) != len(b) or [x.split("=")[0] for x in a] != [y.split("=")[0] for y in b]:
        return stored, fingerprint
    pairs = [(x, y) for x, y in zip(a, b) if x != y]
    return "; ".join(x for x, _ in pairs), "; ".join(y for _, y in pairs)


def _package_version() -> str:
    from . import __version__
    return __version__


class LibraryWriter(Library):
    """Appends prepared conformers to a library, created if it does not exist. Every
    `append` writes whole molecules and then the committed counts, and flushes: what
    was appended before an interruption stays."""

    def __init__(self, path: str, fingerprint: str, options: dict, conformers: int = 0):
        h5py = _h5py()
        self.path = os.fspath(path)
        if not os.path.exists(self.path):
            _create(h5py, self.path, fingerprint, options, conformers)
        super().__init__(self.path, "r+")
        try:
            self.check_continuable(options, conformers)
        except LibraryError:
            self.close()
            raise
        self._truncate()

    def _truncate(self) -> None:
        """Drops the rows of a chunk that was being written when a run was killed."""
        n, m = self._committed()
        for group, count, fields in (("conformers", n, _CONFORMER_FIELDS + _OPTIONAL_FIELDS),
                                     ("errors", m, _ERROR_FIELDS)):
            for f in fields:
                if f"{group}/{f}" not in self._file:     # a library from before the column
                    continue
                d = self._file[f"{group}/{f}"]
                if d.shape[0] > count or (d.shape[0] < count and f not in _OPTIONAL_FIELDS):
                    d.resize((count,))

    def mark_sources(self, begun=(), ended=()) -> None:
        """Says in the file (sources_read) that a run began reading the sources `begun`
        and read the sources `ended` to their end (after their rows are committed)."""
        marks = self.sources_read()
        marks.update({s: marks.get(s) is True for s in begun if marks.get(s) is not True})
        marks.update(dict.fromkeys(ended, True))
        self._file.attrs[_SOURCES_READ] = json.dumps(marks, ensure_ascii=False)
        self._file.flush()

    def append(self, rows: List[LibraryRow], errors=()) -> None:
        """Adds conformer rows and failed records (RecordError) and commits them."""
        n, m = self._committed()
        g = self._file["conformers"]
        if rows:
            k = len(rows)
            for f in _CONFORMER_FIELDS:
                g[f].resize((n + k,))
            # none for rows appended to a library from before the column, or after rows
            # an older build appended without it: a value is always its own row's
            optional = [f for f in _OPTIONAL_FIELDS if f in g and g[f].shape[0] == n]
            for f in optional:
                g[f].resize((n + k,))
            if _PROPERTIES in optional:
                g[_PROPERTIES][n:] = [r.properties for r in rows]
            kept = _PROPERTIES in optional      # a checksum covers what the row holds
            if _CHECKSUM in optional:
                g[_CHECKSUM][n:] = [row_checksum(r.molblock, r.state,
                                                 r.properties if kept else "") for r in rows]
            g["name"][n:] = [r.name for r in rows]
            g["source"][n:] = [r.source for r in rows]
            g["index"][n:] = [r.index for r in rows]
            g["molecule"][n:] = [r.molecule for r in rows]
            g["conformer"][n:] = [r.conformer for r in rows]
            g["molblock"][n:] = [r.molblock for r in rows]
            # one element at a time: h5py takes an object array of one byte array for
            # a 2-D array and refuses it (a chunk of one conformer)
            for i, r in enumerate(rows):
                g["state"][n + i] = np.frombuffer(r.state, dtype=np.uint8)
            g["n_points"][n:] = [r.n_points for r in rows]
            g["seconds"][n:] = [r.seconds for r in rows]
        errors = list(errors)
        e = self._file["errors"]
        if errors:
            k = len(errors)
            for f in _ERROR_FIELDS:
                e[f].resize((m + k,))
            e["source"][m:] = [_nul_spelled(x.source) for x in errors]
            e["index"][m:] = [-1 if x.index is None else x.index for x in errors]
            e["name"][m:] = [_nul_spelled(x.name or "") for x in errors]
            e["message"][m:] = [_nul_spelled(x.message) for x in errors]
        self._file["meta/committed"][:] = [n + len(rows), m + len(errors)]
        self._file.flush()


# HDF5 keeps a variable-length string up to its first NUL, and h5py refuses to write one
# with a NUL inside (ValueError): a row holding one is refused where rows are made
# (prepare_groups; its mol block would not read back as written, nor match its
# checksum), and the text of an error stored is written with the NUL spelled out.
_NUL = "\0"


def _nul_spelled(text: str) -> str:
    return text.replace(_NUL, "\\0")


def _conformer_words(k: int) -> str:
    return "the records' own conformers" if k <= 0 else f"{k} generated conformers per molecule"


def _create(h5py, path: str, fingerprint: str, options: dict, conformers: int) -> None:
    """A new, empty library (under a temporary name, renamed into place: a file at
    `path` is always a whole library)."""
    from .files import atomic_path
    with atomic_path(path) as tmp:
        with h5py.File(tmp, "w") as f:
            f.attrs["format"] = FORMAT
            f.attrs["format_version"] = FORMAT_VERSION
            f.attrs["surfalign_version"] = _package_version()
            f.attrs["fingerprint"] = fingerprint
            f.attrs["options"] = json.dumps(options, sort_keys=True)
            f.attrs["conformers"] = int(conformers)
            f.attrs["created"] = datetime.datetime.now(datetime.timezone.utc).isoformat(
                timespec="seconds")
            text = _str_dtype(h5py)
            g = f.create_group("conformers")
            kinds = {"name": text, "source": text, "index": np.int64, "molecule": np.int64,
                     "conformer": np.int32, "molblock": text,
                     "state": h5py.vlen_dtype(np.uint8), "n_points": np.int32,
                     "seconds": np.float32}
            for name in _CONFORMER_FIELDS:
                # small fixed-size columns compress well; the variable-length ones
                # (their data lives in HDF5's heap) are stored as they are
                compress = {} if kinds[name] in (text,) or name == "state" else \
                    {"compression": "gzip", "compression_opts": 4}
                g.create_dataset(name, shape=(0,), maxshape=(None,), dtype=kinds[name],
                                 chunks=(1024,), **compress)
            g.create_dataset(_CHECKSUM, shape=(0,), maxshape=(None,), dtype=np.uint32,
                             chunks=(1024,), compression="gzip", compression_opts=4)
            g.create_dataset(_PROPERTIES, shape=(0,), maxshape=(None,), dtype=text,
                             chunks=(1024,))
            e = f.create_group("errors")
            for name, kind in (("source", text), ("index", np.int64), ("name", text),
                               ("message", text)):
                e.create_dataset(name, shape=(0,), maxshape=(None,), dtype=kind,
                                 chunks=(256,))
            f.create_group("meta").create_dataset("committed", data=np.zeros(2, np.int64))


__all__ = ["FORMAT", "FORMAT_VERSION", "ChecksumMismatch", "Library", "LibraryError",
           "LibraryRow", "LibraryWriter", "SUFFIXES", "input_library", "is_library",
           "prepare_again", "properties_text", "row_checksum"]


# --------------------------------------------------------------------------- building

# Preparation options that say how a run prepares, not what: threads (the result is the
# same on any number of cores) and keep_surface (a library keeps no mesh, so its
# molecules are prepared without one whatever was asked).
_RUN_OPTIONS = ("threads", "keep_surface")


def stored_options(options: dict) -> dict:
    """The preparation options among `options` that a library's molecules are prepared
    and compared with: all but threads and keep_surface (the one rule for a library's
    options: preparing it, its fingerprint and a screen of it; and for a probe prepared
    as its reference was, align._prepared_probe)."""
    return {k: v for k, v in options.items() if k not in _RUN_OPTIONS}


def library_options(**options) -> dict:
    """The preparation options a library is prepared with and stores: the engine's
    defaults with those given (stored_options), keep_surface recorded as off."""
    from .align import _check_options
    return {**stored_options(_check_options(options)), "keep_surface": False}


def library_fingerprint(**options) -> str:
    """The fingerprint a library prepared with these options (preparation options by
    name, the engine's defaults for the rest) stores: what a run that continues it must
    match."""
    return options_fingerprint(library_options(**options))


def options_fingerprint(options: dict) -> str:
    """The fingerprint of a library's options as library_options gives them (for the
    callers that hold those already, so they are not worked out again)."""
    from . import _engine
    return _engine.fingerprint(**stored_options(options))


def _molblock(molecule) -> str:
    """The record's mol block, kekulized when RDKit can (a record read unsanitised may
    not kekulize: its reading already said so, and the failed attempt says nothing)."""
    from rdkit import Chem
    from .chem import rdkit_messages
    try:
        with rdkit_messages():
            return Chem.MolToMolBlock(molecule.mol)
    except (RuntimeError, ValueError, Chem.KekulizeException):
        return Chem.MolToMolBlock(molecule.mol, kekulize=False)


def prepare_groups(groups, conformers: int, threads: int, options: dict,
                   on_note=None) -> tuple:
    """Prepares whole molecules (ConformerGroup list): their records' conformers, or
    `conformers` generated from each (on_note(line) is called per generation_notes line,
    as for a molecule kept as read). Returns (LibraryRow list, RecordError list)."""
    from .align import prepare_many, thread_count
    from .chem import InputError, RecordError, one_line, rdkit_messages
    from .conformers import ensemble
    errors, todo = [], []
    embed_threads = thread_count(threads)
    for group in groups:
        errors.extend(group.errors)
        try:
            with rdkit_messages():
                members, notes = ensemble(group, conformers, embed_threads)
        except (InputError, ValueError, RuntimeError) as e:
            errors.append(RecordError.of(e, group.source, group.index, group.name))
            continue
        if on_note:
            for note in notes:
                on_note(note)
        for k, molecule in enumerate(members):
            if molecule.mol is None:
                errors.append(RecordError(molecule.source, molecule.index, molecule.name,
                                          "a library needs bonds: give SDF, MOL2 or SMILES, "
                                          "not PQR or XYZR"))
                continue
            todo.append((group, k, molecule))
    with rdkit_messages():
        prepared = prepare_many([m for _, _, m in todo], threads=threads,
                                keep_surface=False, **stored_options(options))
    rows = []
    for (group, k, molecule), p in zip(todo, prepared):
        molblock = None if isinstance(p, Exception) else _molblock(molecule)
        if molblock is not None and _NUL in molblock + group.name:
            p = ValueError("a NUL character in its name or mol block, which a library "
                           "cannot store (its text would end there): remove it")
        if isinstance(p, Exception):
            message = one_line(p)
            errors.append(RecordError(molecule.source, molecule.index,
                                      _nul_spelled(molecule.name),
                                      f"conformer {k}: {message}" if conformers else message))
            continue
        rows.append(LibraryRow(name=group.name, source=group.source, index=molecule.index,
                               molecule=group.index, conformer=k, molblock=molblock,
                               state=p.prepared.__getstate__(), n_points=p.n_points,
                               seconds=float(sum(p.seconds.values())),
                               properties=properties_text(molecule.mol)))
    # a conformer that failed leaves a gap in the numbers: renumber from 0 per molecule
    # (a molecule's rows are recognised by conformer 0)
    number, last = 0, None
    for row in rows:
        key = (row.source, row.molecule)
        number = number + 1 if key == last else 0
        last = key
        row.conformer = number
    return rows, errors


def input_library(inputs, conformers: int, output=None) -> tuple:
    """(path, K) of the .surf library among `inputs` whose conformers a run prepares
    again, K being its --conformers (what the new library says of its conformers); (None,
    conformers) for molecule files. The one rule of a .surf input, for prepare_library
    and the command line: it stands alone (its rows are named by their own sources, a
    molecule file beside it has no place among them), conformers are its own (asking for
    K is an error: the conformers are the stored ones), and it is not the output
    (input_library_path); and it opens as a library."""
    path = input_library_path(inputs, conformers, output)
    if path is None:
        return None, conformers
    with Library(path) as lib:
        return path, lib.conformers


def input_library_path(inputs, conformers: int, output=None) -> Optional[str]:
    """The .surf library among `inputs` (None: molecule files) by input_library's rules
    that need no look inside it; a LibraryError for one broken."""
    surf = [os.fspath(p) for p in inputs if isinstance(p, (str, os.PathLike))
            and is_library(p)]
    if not surf:
        return None
    if len(inputs) > 1:
        raise LibraryError(f"{surf[0]}: a .surf library is prepared again on its own, not "
                           "with other inputs: prepare each into its own library")
    path = surf[0]
    if conformers:
        raise LibraryError(f"{path}: conformers (--conformers) apply to molecule files: "
                           "a .surf library's conformers are prepared again as stored")
    if output is not None and same_file(output, path):
        raise LibraryError(f"{path}: the library prepared again cannot be the output: "
                           "give a new file (-o NEW.surf)")
    return path


# rows of a .surf input read at a time (whole molecules; their mol blocks are in memory)
_READ_ROWS = 1024


def _library_groups(lib: Library) -> Iterator:
    """The molecules of a library (ConformerGroup), in file order, each of its rows of
    one (source, molecule) read from their mol blocks as the records they were: the
    record's source and index, the molecule's first record index, the stored hydrogens.
    A mol block that does not read back, or a row whose checksum does not match, is an
    error of its group. Rows are read a chunk at a time; their states are read for the
    checksum only, never restored (a library of another state version reads)."""
    from .chem import InputError
    from .conformers import ConformerGroup
    for start, stop in lib.molecule_bounds(_READ_ROWS):
        rows = lib.rows(start, stop)
        group = None
        for row in rows:
            if group is None or (row.source, row.molecule) != (group.source, group.index):
                if group is not None:
                    yield group
                group = ConformerGroup(name=row.name, source=row.source, index=row.molecule)
            try:
                row.verify()
                group.molecules.append(row.record()[0])
            except InputError as e:
                group.errors.append(e.error)
            except ChecksumMismatch as e:
                group.errors.append(row.damaged(e))
        if group is not None:
            yield group


def _stored_spelling(path, sources: set, output: str) -> str:
    """path as a library that holds records of that same file names it (its sources
    are the paths as first given: `a.smi`, not `./a.smi` or `/abs/a.smi` of a resumed
    run, which would pass over none of them and store every molecule again)."""
    path = os.fspath(path)
    if path in sources or not os.path.exists(path):
        return path
    same = sorted(s for s in sources if same_file(s, path))
    if same:
        return same[0]
    # a relative source of a run in another directory cannot be found from here: a file
    # of its name may be it (resumed from elsewhere) or another; either guess is wrong
    # once, storing it twice or not at all. An absolute source not found names no other
    # directory: that file was moved or deleted, and this one is a new input
    unknown = sorted(s for s in sources if not os.path.isabs(s) and not os.path.exists(s)
                     and os.path.basename(s) == os.path.basename(path))
    if unknown:
        raise LibraryError(f"{output} holds records of {unknown[0]}, a path not found "
                           "from here (the library prepared in another directory, or the "
                           f"file moved or deleted): if {path} is that file, continue from "
                           "the directory the library was prepared in; if it is another, "
                           "give it another name (--overwrite starts afresh)")
    return path


def new_inputs(output: str, inputs) -> tuple:
    """(the molecule files of `inputs` that the library `output` has never begun reading,
    the sources it knows: Library.known_sources): what continuing it would add rather than
    resume. No new input when the file does not exist, is no library (the writer says
    why), or was written before runs marked what they began (sources_read: such a
    library claims nothing, and its interrupted run must still continue). An input that
    does not exist is left to the reader, which says so; a relative path the library
    knows by another spelling of the same file is not new (_stored_spelling)."""
    if not os.path.exists(output):
        return [], set()
    try:
        with Library(output) as lib:
            if not lib.sources_read():
                return [], set()
            known = lib.known_sources()
    except LibraryError:
        return [], set()
    paths = [os.fspath(p) for p in inputs]
    return [p for p in paths if os.path.exists(p)
            and _stored_spelling(p, known, output) not in known], known


def refuse_new_inputs(output: str, inputs, front_end: str) -> None:
    """LibraryError when continuing the library `output` would add molecule files it
    holds none of: a mistyped -o would merge two libraries. Adding them is asked for
    (--append, append=True); the message names the front end's own spelling."""
    from .chem import option_advice
    new, known = new_inputs(output, inputs)
    if not new:
        return
    known = sorted(known)
    held = ", ".join(known[:3]) + (f" and {len(known) - 3} more" if len(known) > 3 else "")
    added = new[0] + (f" and {len(new) - 1} more" if len(new) > 1 else "")
    afresh = "--overwrite starts it afresh" if front_end == "cli" else \
        "another output name starts afresh"
    raise LibraryError(f"{output} exists and holds the records of {held}, none of "
                       f"{added}: {option_advice(front_end, 'append', True)} adds them to "
                       f"it, {afresh}")


def prepare_library(inputs, output: str, *, conformers: int = 0, threads: int = 0,
                    chunk: int = DEFAULT_CHUNK, add_hs: bool = True, embed: bool = False,
                    max_atoms: Optional[int] = DEFAULT_MAX_ATOMS, on_error=None,
                    on_note=None, progress=None, read=None, append: bool = False,
                    front_end: str = "python", **options) -> dict:
    """Prepares every molecule of `inputs` (molecule files, also .gz) into the library
    `output` (.surf), continuing it if it exists (a resumed run: records it holds are
    skipped); an input it has never begun reading (new_inputs) is refused with a
    LibraryError unless append=True, as a mistyped output would merge two libraries
    (front_end: whose spelling the message gives). Writes and flushes a chunk of `chunk` molecules at a time. on_error(err)
    is called per RecordError, on_note(line) per note on generated conformers (a
    molecule ETKDG built none for, kept as read: conformers.generation_notes);
    progress(records done, records in all or None); read:
    what reads a file, read_molecules or one taking its arguments, skip included (the
    command line's says what was done to the records). Returns counts: molecules,
    conformers, errors, skipped (records already in the file), and what the file then
    holds, stored_conformers and stored_errors (a resumed run's errors from before). A
    file the call created that would hold no molecule is removed (nothing written),
    also when the call stops with an error; one that existed before it never is.

    `inputs` may instead be one .surf library (input_library): its stored conformers
    are prepared again, with this surfalign and these options, from their mol blocks as
    they are (add_hs, embed, max_atoms and read do not apply), each keeping its name,
    source, record index, molecule and conformer number; its stored errors are carried
    over. A library of another surfalign or state version reads: only its mol blocks
    are used."""
    from .chem import count_records, read_molecules
    from .conformers import MAX_CONFORMERS, OpenGroup, conformer_groups
    if isinstance(inputs, (str, os.PathLike)):
        inputs = [inputs]
    inputs = list(inputs)
    # what screen, prepare and Library read as a library is told by its name
    check_ending(os.fspath(output), SUFFIXES, "a prepared library")
    for x in inputs:        # a library row names its record by file and index
        if not isinstance(x, (str, os.PathLike)):
            raise TypeError(f"prepare_library reads molecule files (paths), not a "
                            f"{type(x).__name__}: write the molecules to an SDF first")
    # each read in turn would store its records again
    refuse_repeated(inputs, "a library holds each record once")
    # said before the file is created, as `screen` says them
    from .align import whole_numbers
    conformers, threads, chunk = whole_numbers(
        conformers=(conformers, 0, MAX_CONFORMERS), threads=(threads, 0),
        chunk=(chunk, 1)).values()
    again = input_library_path(inputs, conformers, output)
    opts = library_options(**options)
    fingerprint = options_fingerprint(opts)
    counts = {"molecules": 0, "conformers": 0, "errors": 0, "skipped": 0}
    total = None
    if progress and not again:  # counting reads every file once more: for a progress line
        totals = [count_records(p) for p in inputs]
        total = None if None in totals else sum(totals)
    done_records = 0

    def failed(errors) -> None:
        counts["errors"] += len(errors)
        for e in errors if on_error else ():
            on_error(e)

    def groups():
        if old is not None:
            yield from _library_groups(old)
            return
        stored_sources = {source for source, _ in done}     # every input's, before any
        # spelled as the library knows them, marks included: a resume given ./b.smi
        # for the b.smi an interrupted run began must end b.smi's mark, not a new one
        paths = [_stored_spelling(p, stored_sources | set(writer.sources_read()), output)
                 for p in inputs]
        # every input begun now, each read to its end once its last molecule is
        # committed (flush): a screen of a library whose prepare stopped part way, even
        # before a file's first record, says so, and running the same command again
        # continues it without --append
        # (a path that does not exist is the reader's error, and no source)
        writer.mark_sources(begun=[os.fspath(p) for p in paths if os.path.exists(p)])
        for path in paths:
            if stored_sources and path not in stored_sources and on_note and append:
                # said, because the same molecules in a file of another name would be
                # stored twice
                on_note(f"{path} is new to {output}: its records are added to those "
                        "the library holds")
            reading = OpenGroup()

            def stored(record, reading=reading) -> bool:
                # a record the library holds, or one continuing a molecule it holds
                # (with K generated conformers only its first record is stored)
                if (record.source, record.index) in done:
                    return True
                group = reading.continued_by(record)
                return group is not None and (group.source, group.index) in done
            # what the library holds is passed over before it is embedded again
            yield from conformer_groups((read or read_molecules)(
                os.fspath(path), add_hs=add_hs, embed=embed, max_atoms=max_atoms,
                skip=stored), reading)
            if os.path.exists(path):
                ended.append(os.fspath(path))

    if not again and not append:
        refuse_new_inputs(output, inputs, front_end)
    created = not os.path.exists(output)
    opened = False      # the output opened by this call's writer, not another's
    held = 0            # conformers the output holds (committed)
    try:
        # A .surf input is opened once, before the output is created (a file that is no
        # library stops the run there), and read for its conformers, rows and errors.
        with (Library(again) if again else contextlib.nullcontext()) as old, \
                LibraryWriter(output, fingerprint, opts,
                              conformers if old is None else old.conformers) as writer:
            opened = True
            if progress and old is not None:
                total = len(old)
            done = writer.done()
            batch = []
            ended = []      # sources read to their end whose rows may not be committed yet

            def flush():
                nonlocal done_records, held
                # conformers is 0 for a .surf input (input_library refuses any other)
                rows, errors = prepare_groups(batch, conformers, threads, opts, on_note)
                writer.append(rows, [e for e in errors if e.index is not None])
                held = len(writer)
                # the groups taken by now hold every molecule of the files ended
                writer.mark_sources(ended=ended)
                ended.clear()
                failed(errors)
                counts["conformers"] += len(rows)
                counts["molecules"] += len({(r.source, r.molecule) for r in rows})
                done_records += sum(g.n_records for g in batch)
                batch.clear()
                if progress:
                    progress(done_records, total)

            try:
                for group in groups():
                    if group.errors and not group.molecules and \
                            all(e.index is None for e in group.errors):
                        failed(group.errors)        # the file as a whole
                        continue
                    if (group.source, group.index) in done:
                        counts["skipped"] += group.n_records
                        done_records += group.n_records
                        continue
                    batch.append(group)
                    if len(batch) >= chunk:
                        flush()
            except BaseException:
                # stopped (Ctrl-C) with nothing waiting to be written: the files ended
                # so far are committed whole, and say so
                if not batch:
                    writer.mark_sources(ended=ended)
                raise
            if batch:
                flush()
            writer.mark_sources(ended=ended)
            if old is not None:
                # its conformers all prepared again: the new library says of their sources
                # what the old one said
                marks = old.sources_read()
                writer.mark_sources(begun=[s for s, read in marks.items() if not read],
                                    ended=[s for s, read in marks.items() if read])
                # the old library's errors, last: once carried (a resumed run finds them
                # among the file's errors) they are neither stored nor reported again
                have = {(e.source, e.index) for e in writer.errors()}
                carried = [e for e in old.errors() if (e.source, e.index) not in have]
                writer.append([], carried)
                failed(carried)
            counts["stored_conformers"] = held = len(writer)
            counts["stored_errors"] = writer.n_errors
    finally:
        if created and opened and not held:
            # a file this call created that holds no molecule (only errors, or nothing)
            # is removed, at the end or when the run stops with an error: nothing
            # readable writes nothing, nothing half-written is left, and a second call,
            # say with embed=True, is then not a continuation that skips those records
            # as stored. A library that existed before the call is never removed.
            with contextlib.suppress(FileNotFoundError):
                os.remove(output)
    return counts
