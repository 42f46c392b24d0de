"""Output files: written whole or not at all, checked before any work, never clobbered.

Every file is written to a temporary name in its own directory and renamed when complete
(`os.replace` is atomic on one file system), so a crash never leaves half a file. One rule
for every output of every subcommand: a file that exists is never replaced unless the
run was given --overwrite, and that is checked before any work (`check_output_file`,
`refuse_existing`).
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import re
import sys
import tempfile
from typing import Iterator, Optional


class OutputError(OSError):
    """An output path that cannot be written; the message names it and says why."""


class RepeatedInput(ValueError):
    """An input file given twice to one run; the message names both spellings."""


def same_file(a, b) -> bool:
    """a and b name one file: the same spelling, or two spellings of one that exists
    (./a.smi, its absolute path, a link): the one test of a run's files against each
    other."""
    a, b = os.fspath(a), os.fspath(b)
    return a == b or (os.path.exists(a) and os.path.exists(b) and os.path.samefile(a, b))


def refuse_repeated(paths, why: str) -> None:
    """Raises RepeatedInput naming the first file of `paths` given twice (overlapping
    globs, a.smi and ./a.smi) and why that is wrong (`why`: each record read, stored or
    ranked twice); objects other than paths are passed over."""
    paths = [os.fspath(p) for p in paths if isinstance(p, (str, os.PathLike))]
    for k, x in enumerate(paths):
        for y in paths[:k]:
            if same_file(x, y):
                also = "" if x == y else f" (also as {y})"
                raise RepeatedInput(f"{x} is given twice{also}: {why}")


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


# Temporary files not yet renamed into place or removed. A signal can interrupt a run
# between creating one and entering the block that would remove it; the command line
# removes what is left here on its way out (remove_temporaries).
_LIVE: set = set()


def _temporary_next_to(path: str) -> str:
    directory = os.path.dirname(os.path.abspath(path))
    try:
        fd, tmp = tempfile.mkstemp(dir=directory, prefix=f".{os.path.basename(path)}.",
                                   suffix=".tmp")
    except OSError as e:        # named by the file asked for, not the temporary's name
        raise type(e)(e.errno, e.strerror, path) from None
    _LIVE.add(tmp)
    os.close(fd)
    return tmp


def _remove(tmp: str) -> None:
    with contextlib.suppress(OSError):
        os.remove(tmp)
    _LIVE.discard(tmp)


def track_temporary(path: str) -> None:
    """Counts `path`, a file of this run only that it removes itself when done
    (discard_temporary), among the temporaries removed on the way out: an error that
    ends the run unforeseen does not leave it behind."""
    _LIVE.add(path)


def discard_temporary(path: str) -> None:
    """Removes a file given to track_temporary (or none)."""
    _remove(path)


def remove_temporaries() -> None:
    """Removes every temporary file of this process that was neither committed nor
    discarded (after an interruption)."""
    for tmp in list(_LIVE):
        _remove(tmp)


def _commit(tmp: str, path: str) -> None:
    os.chmod(tmp, 0o666 & ~_umask())     # mkstemp makes 0600; outputs are ordinary files
    os.replace(tmp, path)
    _LIVE.discard(tmp)


@contextlib.contextmanager
def atomic_path(path: str) -> Iterator[str]:
    """Yields a temporary path next to `path`; renames it to `path` if the block succeeds,
    removes it otherwise."""
    tmp = _temporary_next_to(path)
    try:
        yield tmp
        _commit(tmp, path)
    except BaseException:
        _remove(tmp)
        raise


class AtomicFile:
    """A text file written over a long run (one record after another) under a temporary
    name next to `path`: commit() renames it into place, discard() removes it. Used as a
    context manager it commits when the block succeeds and discards otherwise."""

    def __init__(self, path: str, newline: Optional[str] = None):
        self.path = path
        self._tmp = _temporary_next_to(path)
        self.file = open(self._tmp, "w", encoding="utf-8", newline=newline)

    def write(self, text: str) -> None:
        self.file.write(text)

    def commit(self) -> None:
        self.file.close()
        try:
            _commit(self._tmp, self.path)
        except BaseException:
            _remove(self._tmp)
            raise

    def discard(self) -> None:
        self.file.close()
        _remove(self._tmp)

    def __enter__(self):
        return self

    def __exit__(self, kind, value, tb):
        if kind is None:
            self.commit()
        else:
            self.discard()
        return False


def write_text(path: str, text: str) -> None:
    """Writes text atomically; '-' means standard output."""
    if path == "-":
        sys.stdout.write(text)
        sys.stdout.flush()
        return
    with atomic_path(path) as tmp:
        with open(tmp, "w", encoding="utf-8") as f:
            f.write(text)


def json_safe(value):
    """JSON has no NaN or infinity: they become null (the one rule of every JSON
    surfalign writes and of the results' to_dict())."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    return value


def write_json(path: str, document) -> None:
    write_text(path, json.dumps(json_safe(document), indent=1, allow_nan=False) + "\n")


def check_output_file(path: str, inputs=(), overwrite: bool = False,
                      extensions: Optional[tuple] = None) -> None:
    """Raises OutputError unless `path` can be created ('-' always can): its directory
    exists and takes files, it is not one of the `inputs` (a run never writes over what
    it reads), it does not exist unless `overwrite`, its name does not end in .gz (no
    output is compressed), and it ends in one of `extensions` (lower case, with the
    dot) when they are given."""
    if path == "-":
        return
    if path.lower().endswith(".gz"):
        # every reader of a .gz (zcat, pandas, surfalign's own) expects gzip there
        raise OutputError(f"cannot write {path}: surfalign writes it uncompressed; give "
                          "a name without .gz (and gzip it afterwards)")
    if extensions:
        check_ending(path, extensions)
    for given in inputs:
        if same_file(given, path):
            raise OutputError(f"cannot write {path}: it is an input of this run")
    refuse_existing([path], overwrite)
    directory = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(directory):
        shown = os.path.dirname(path) or "."
        if os.path.exists(directory):
            raise OutputError(f"cannot write {path}: {shown} is a file, not a directory")
        raise OutputError(f"cannot write {path}: directory {shown} does not exist")
    _probe_directory(directory, path)


def check_ending(path: str, extensions, kind: Optional[str] = None) -> None:
    """Raises OutputError unless `path` ends in one of `extensions` (lower case, with the
    dot); kind: what the file is, for the message (default: the first ending, 'SDF')."""
    if not path.lower().endswith(tuple(extensions)):
        raise OutputError(f"cannot write {path}: the file written is "
                          f"{kind or extensions[0][1:].upper()}; give a name ending in "
                          f"{' or '.join(extensions)}")


def prepare_output_dir(path: str) -> None:
    """Creates the directory if needed; raises OutputError unless files can be made in it."""
    if os.path.exists(path) and not os.path.isdir(path):
        raise OutputError(f"cannot write into {path}: it is a file, not a directory")
    try:
        os.makedirs(path, exist_ok=True)
    except OSError as e:
        raise OutputError(f"cannot create directory {path}: {e.strerror}") from None
    _probe_directory(path, path)


def _probe_directory(directory: str, shown: str) -> None:
    # os.access is not enough (read-only mounts, ACLs): really create a file.
    try:
        fd, tmp = tempfile.mkstemp(dir=directory, prefix=".surfalign-check.")
    except OSError as e:
        raise OutputError(f"cannot write {shown}: {e.strerror}") from None
    _LIVE.add(tmp)
    os.close(fd)
    _remove(tmp)


def safe_file_stem(name: str, default: str = "molecule") -> str:
    """A file name stem from a molecule name: letters (of any script: phénol stays
    phénol, not ph_nol), digits and ._- only, in Unicode's composed form (NFC, as a file
    system lists it back), at most 80 characters and 200 bytes of UTF-8 (a file name's
    limit is 255), never hidden and never empty."""
    import unicodedata
    stem = re.sub(r"[^\w.-]+", "_", unicodedata.normalize("NFC", name)).strip("._")[:80]
    while len(stem.encode("utf-8")) > 200:
        stem = stem[:-1]
    return stem or default


def refuse_existing(paths, overwrite: bool = False) -> None:
    """Raises OutputError naming the first of `paths` that exists (and how many do),
    unless `overwrite`: an earlier result is never replaced silently. A directory at one
    of them is refused even so: it is no earlier result (--overwrite would remove it,
    or fail to)."""
    paths = [p for p in paths if p != "-"]
    for path in paths:
        if os.path.isdir(path):
            raise OutputError(f"cannot write {path}: it is a directory")
    if overwrite:
        return
    existing = [p for p in paths if os.path.lexists(p)]
    if existing:
        more = f" (and {len(existing) - 1} more)" if len(existing) > 1 else ""
        raise OutputError(f"cannot write {existing[0]}: it exists{more}; give a new name "
                          "or --overwrite to replace it")


class UniqueNames:
    """Hands out file paths in a directory, one per molecule, never the same twice in a
    run: a name already taken gets _2, _3, ... (two records called 'ethanol' give
    ethanol.ply and ethanol_2.ply). Files from before the run are `refuse_existing`'s
    business: the paths are handed out before any work and checked together."""

    def __init__(self, directory: str, suffix: str):
        self.directory = directory
        self.suffix = suffix
        self._used: set = set()

    def path(self, name: str) -> str:
        stem = safe_file_stem(name)
        candidate, k = stem, 1
        while True:
            file_name = candidate + self.suffix
            if file_name not in self._used:
                self._used.add(file_name)
                return os.path.join(self.directory, file_name)
            k += 1
            candidate = f"{stem}_{k}"
