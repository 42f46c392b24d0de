"""What the subcommands share: argument types, stderr messages, reading the inputs."""

from __future__ import annotations

import argparse
import contextlib
import inspect
import os
import re
import signal
import sys
import time
from typing import Optional

from ..chem import (DEFAULT_MAX_ATOMS, Molecule, RecordError, SkippedRecord,  # noqa: F401
                    counted, one_line, rdkit_messages, read_molecules, record_where)
from ..files import OutputError, RepeatedInput, UniqueNames, check_ending, \
    check_output_file, prepare_output_dir, refuse_existing, refuse_repeated

EXIT_OK, EXIT_SOME_FAILED, EXIT_USAGE = 0, 1, 2


class UsageError(Exception):
    """A mistake in the command line or an output that cannot be written (exit 2)."""


class ArgumentParser(argparse.ArgumentParser):
    def error(self, message):
        # one line, not argparse's usage block: the user sees what is wrong at once
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message} (see {self.prog} --help)\n")

    def parse_args(self, args=None, namespace=None):
        # an option the command does not know is said by the command's own parser (its
        # --help, not the program's), with the option it likely meant (--spacng: --spacing)
        parsed, extras = self.parse_known_args(args, namespace)
        if extras:
            command = self._command_parser(parsed)
            import difflib
            known = [o for a in command._actions for o in a.option_strings]
            close = [difflib.get_close_matches(x.split("=")[0], known, n=1, cutoff=0.75)
                     for x in extras if x.startswith("--")]
            meant = [c[0] for c in close if c]
            hint = f"; did you mean {meant[0]}?" if meant else ""
            command.error(f"unrecognized arguments: {' '.join(extras)}{hint}")
        return parsed

    def _command_parser(self, parsed) -> argparse.ArgumentParser:
        """The parser of the subcommand parsed (or this one, without subcommands)."""
        for action in self._actions:
            if isinstance(action, argparse._SubParsersAction):
                return action.choices.get(getattr(parsed, action.dest, None), self)
        return self


class OnOff(argparse.BooleanOptionalAction):
    """--NAME / --no-NAME that refuses the two together, as surfalign-engine does,
    where argparse's BooleanOptionalAction keeps whichever came last: the same command
    line is one error in both front ends, not a run in one of them."""

    def __call__(self, parser, namespace, values, option_string=None):
        given = f"_given_{self.dest}"       # the namespace's own: a parser is reused
        first = getattr(namespace, given, option_string)
        if first != option_string:
            parser.error(f"give {self.option_strings[0]} or {self.option_strings[1]}, "
                         "not both")
        setattr(namespace, given, option_string)
        super().__call__(parser, namespace, values, option_string)


def positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got '{text}'") from None
    if not value > 0 or value == float("inf"):
        raise argparse.ArgumentTypeError(f"must be a number > 0, got {text}")
    return value


# A whole number as surfalign-engine reads one (C's strtoll in base 10): leading white
# space, a sign, ASCII digits and nothing after; int() would also take trailing space,
# '1_0' and other scripts' digits, which the native command line refuses.
_WHOLE_NUMBER = re.compile(r"[ \t\n\v\f\r]*[+-]?[0-9]+")


def any_whole_number(text: str) -> int:
    """An argparse type: any whole number, else a one-line argument error."""
    if not _WHOLE_NUMBER.fullmatch(text):
        raise argparse.ArgumentTypeError(f"expected a whole number, got '{text}'")
    digits = text.strip().lstrip("+-").lstrip("0")
    if len(digits) > 19:
        # beyond any bound; int() of a text this long may also refuse it (Python's limit
        # on converting digits), and each check says the number as given
        return -(10 ** 19) if text.strip().startswith("-") else 10 ** 19
    return int(text)


def whole_number(minimum: Optional[int], maximum: Optional[int] = None):
    """An argparse type: a whole number >= minimum and <= maximum (None: the bounds of
    the numbers the engine takes, as surfalign-engine reads every number), else a
    one-line argument error."""
    from ..align import ENGINE_INT_MAX, ENGINE_INT_MIN, lower_bound
    minimum = ENGINE_INT_MIN if minimum is None else minimum
    maximum = ENGINE_INT_MAX if maximum is None else maximum

    def parse(text: str) -> int:
        value = any_whole_number(text)
        if value < minimum:
            raise argparse.ArgumentTypeError(f"must be {lower_bound(minimum)}, got {text}")
        if value > maximum:
            raise argparse.ArgumentTypeError(f"must be at most {maximum}, got {text}")
        return value
    return parse


positive_int = whole_number(1)

# A --threads value: any whole number here, kept as given until check_threads reads it:
# its range is the engine's thread_count's, said in the engine's words as
# surfalign-engine says them, which put the text given back for a number beyond a long
# long.
def thread_option(text: str) -> str:
    """An argparse type: the text of any whole number, else a one-line argument error."""
    any_whole_number(text)
    return text


def check_threads(args) -> None:
    """args.threads as the number of the text given, or a UsageError when it is outside
    the engine's range (thread_count), in the words of surfalign-engine's
    threads_option: "--" and the engine's message."""
    from .. import _engine
    from ..align import thread_count
    given = getattr(args, "threads", None)
    if not isinstance(given, str):
        return
    threads = any_whole_number(given)
    try:
        thread_count(threads)
    except ValueError as e:
        said = one_line(e)
        if threads > _engine.LLONG_MAX:
            said = said.replace(str(threads), given, 1)
        raise UsageError(f"--{said}") from None
    args.threads = threads


def add_threads_option(parser: argparse.ArgumentParser) -> None:
    """--threads N: molecules prepared at once (the output does not depend on it)."""
    parser.add_argument("--threads", type=thread_option, default=0, metavar="N",
                        help="molecules prepared at once, one per core (default 0: every "
                             "core); the output is the same for any N")


def api_default(function, name: str):
    """The default of a parameter of the Python API: the one place a command line
    default comes from, so `surfalign.align(...)` and `surfalign align` agree."""
    return inspect.signature(function).parameters[name].default


def add_surface_options(parser: argparse.ArgumentParser, stage: str = "prepare",
                        library_note: bool = False) -> None:
    """--probe and --density, with the engine's defaults (the one place they are set):
    the preparation's (`surfalign.prepare_defaults()`, for points and align) or, with
    stage="surface", the surface stage's (`_engine.surface_defaults()`, a finer mesh
    for its area and volume). With library_note the parsed default is None (the help
    still names the engine's), so that an option given, even at its default value, can
    be told from one not given, against a .surf library's own."""
    from .. import _engine
    defaults = _engine.surface_defaults() if stage == "surface" else _engine.prepare_defaults()
    probe, density = defaults["probe_radius"], defaults["vertex_density"]
    note = ", or a .surf library's own" if library_note else ""
    parser.add_argument("--probe", "--probe-radius", dest="probe_radius", type=positive_float,
                        default=None if library_note else probe, metavar="R",
                        help=f"solvent probe radius in Å (default {probe:g}, water{note})")
    why = "as in Baum & Hege 2006" if stage == "surface" else \
        "the points go onto the exact SES; `surfalign surface` meshes at 20"
    parser.add_argument("--density", "--vertex-density", dest="vertex_density",
                        type=positive_float, default=None if library_note else density,
                        metavar="V",
                        help=f"SES mesh vertices per Å² (default {density:g}; {why}{note})")


def add_spacing_option(parser: argparse.ArgumentParser, library_note: bool = False) -> None:
    """--spacing D with the preparation's default (`surfalign.prepare_defaults()`); with
    library_note the default is None, so that a .surf library's own spacing applies."""
    from .. import _engine
    spacing = _engine.prepare_defaults()["spacing"]
    note = ", or a .surf library's own" if library_note else ""
    parser.add_argument("--spacing", type=positive_float,
                        default=None if library_note else spacing, metavar="D",
                        help=f"distance between surface points in Å (default {spacing:g}{note})")


def add_surface_hydrogens_option(parser: argparse.ArgumentParser,
                                 library_note: bool = False) -> None:
    """--[no-]surface-hydrogens with the engine's default and help line (the option
    table of surfalign/prepare.hpp); with library_note the parsed default is None, as
    add_surface_options says why."""
    from .. import _engine
    default = _engine.prepare_defaults()["surface_hydrogens"]
    helptext = _engine.prepare_option_help()["surface_hydrogens"]
    note = ", or a .surf library's own" if library_note else ""
    parser.add_argument("--surface-hydrogens", action=OnOff,
                        default=None if library_note else default,
                        help=f"{helptext} (default {'on' if default else 'off'}{note})")


def preparation_options(args) -> dict:
    """The preparation options of the command line (--spacing, --probe, --density,
    --[no-]surface-hydrogens) that were given (with library_note, one not given is None
    and left out: a .surf library's own apply), checked (check_preparation_options)."""
    names = ("spacing", "probe_radius", "vertex_density", "surface_hydrogens")
    prep = {name: getattr(args, name) for name in names if getattr(args, name) is not None}
    check_preparation_options(**prep)
    return prep


def check_preparation_options(**options) -> None:
    """The engine's range checks on the preparation options (probe radius, mesh
    density, spacing, ...), said before any work as a usage error (exit 2), as
    surfalign-engine says them."""
    from .. import _engine
    try:
        _engine.fingerprint(**options)      # validates them as prepare() would
    except (ValueError, TypeError) as e:
        raise UsageError(one_line(e)) from None


# The endings each kind of output file takes: the file written is of that kind, so a
# name of another kind's ending (scores.tsv) would be misleading.
SDF_EXTENSIONS = (".sdf", ".sd")
HTML_EXTENSIONS = (".html", ".htm")
PNG_EXTENSIONS = (".png",)
CSV_EXTENSIONS = (".csv",)


def need_file_names(*outputs) -> None:
    """A UsageError for an output that is written as a file only but was given as '-'
    (standard output): outputs as (flag, path or None)."""
    for flag, path in outputs:
        if path == "-":
            raise UsageError(f"{flag} needs a file name, not '-'")


def need_ending(path: str, extensions, kind: str) -> None:
    """A UsageError unless `path` ends in one of `extensions`: what check_outputs says of
    a file's ending, for an output checked apart (a .surf that may be continued)."""
    try:
        check_ending(path, extensions, kind)
    except OutputError as e:
        raise UsageError(str(e)) from None


def cannot_write(e: OSError) -> str:
    """The one line of an output that failed part way: why, and the file."""
    return one_line(f"cannot write: {e.strerror or e}"
                    + (f" ({e.filename})" if e.filename else ""))


def check_outputs(args, files=(), directories=(), inputs=()) -> None:
    """Every output can be written, or a UsageError before any work: files as
    (path, extensions or None), directories as paths (created if needed); with
    --overwrite an existing file may be replaced, without it a file that exists stops
    the run (`surfalign.files`). Two file outputs of the run may not name one file, nor
    a file output a directory output: the second written would replace the first (two
    directories may be one: their files' endings differ)."""
    if "-" in directories:      # '-' is standard output, for a JSON or table only
        raise UsageError("cannot write into '-': an output directory needs a name, "
                         "not '-' (standard output)")
    seen = set()
    given_dirs = {os.path.realpath(d) for d in directories if d}
    for path, _ in files:
        if not path or path == "-":
            continue
        key = os.path.realpath(path)
        if key in seen or key in given_dirs:
            raise UsageError(f"cannot write {path}: it is given for two outputs of this "
                             "run; give each its own name")
        seen.add(key)
    try:
        for path, extensions in files:
            if path:
                check_output_file(path, inputs, args.overwrite, extensions)
        for directory in directories:
            if directory:
                prepare_output_dir(directory)
    except OutputError as e:
        raise UsageError(str(e)) from None


def planned_files(directory: Optional[str], suffix: str, names, overwrite: bool,
                  taken=()) -> list:
    """One path in `directory` per name (unique within the run, see UniqueNames), all
    handed out before any work; a UsageError when one exists and not `overwrite`, or
    is one of the run's own named outputs `taken` (--json x.csv beside --points-out
    . for a molecule named x: one file would silently hold the other). None per name
    without a directory."""
    names = list(names)
    if not directory:
        return [None] * len(names)
    unique = UniqueNames(directory, suffix)
    paths = [unique.path(name) for name in names]
    given = {os.path.realpath(p): p for p in taken if p and p != "-"}
    for name, path in zip(names, paths):
        if os.path.realpath(path) in given:
            raise UsageError(f"cannot write {given[os.path.realpath(path)]}: it is also the "
                             f"file {path} of {name}; give it another name")
    try:
        refuse_existing(paths, overwrite)
    except OutputError as e:
        raise UsageError(str(e)) from None
    return paths


def output_name(path: str) -> str:
    """An output as a message names it: '-' is standard output."""
    return "standard output" if path == "-" else path


def print_files(files) -> None:
    """The end of a summary: the files a run wrote, `label: path` per line, (label,
    path) pairs with path None left out, after a blank line (none written: nothing)."""
    files = [(label, path) for label, path in files if path]
    if files:
        print()
        for label, path in files:
            print(f"{label + ':':<9} {path}")


# The exit statuses of a run stopped by SIGTERM and by Ctrl-C, as the shell reports them.
EXIT_TERMINATED = 128 + signal.SIGTERM
EXIT_INTERRUPTED = 130


def interrupted_status(e: KeyboardInterrupt) -> int:
    """The exit status of a run stopped by `e`: EXIT_TERMINATED for SIGTERM (the
    command line's Terminated, raised by cli._terminate), EXIT_INTERRUPTED for Ctrl-C."""
    return EXIT_TERMINATED if type(e).__name__ == "Terminated" else EXIT_INTERRUPTED


def interruption(status: int) -> str:
    """What stopped a run of exit status `status` (interrupted_status), as a summary
    says it."""
    return "SIGTERM" if status == EXIT_TERMINATED else "Ctrl-C"


@contextlib.contextmanager
def signals_held():
    """Ctrl-C and SIGTERM taken after the block, not inside it: what it writes for one
    record (an aligned probe's SDF records, points and JSON record) is all written or
    none of it, so the outputs of an interrupted run agree on what was done. Main
    thread only (where signals are handled)."""
    caught = []
    kinds = (signal.SIGINT, signal.SIGTERM)
    previous = {s: signal.signal(s, lambda signum, frame: caught.append(signum))
                for s in kinds}
    try:
        yield
    finally:
        # blocked while both are restored: signal.signal runs a pending handler first,
        # and one raising then would leave the other signal on the catcher
        signal.pthread_sigmask(signal.SIG_BLOCK, kinds)
        try:
            for s, handler in previous.items():     # None: one set outside Python
                signal.signal(s, signal.SIG_DFL if handler is None else handler)
        finally:
            signal.pthread_sigmask(signal.SIG_UNBLOCK, kinds)
        if caught:          # delivered again, to the handler it was meant for
            signal.raise_signal(caught[0])


def errors_above(n: int) -> str:
    """'(1 error above)', '(3 errors above)': the count of the error lines said before."""
    return f"({counted(n, 'error')} above)"


def no_readable_input(errors: list, what: str = "input") -> UsageError:
    """The error of a run whose every record failed to read: nothing is written."""
    return UsageError(f"no readable {what} {errors_above(len(errors))}: nothing written")


def add_reading_options(parser: argparse.ArgumentParser) -> None:
    """--no-add-hs, --embed and --max-atoms: how records are read (see reading_options)."""
    parser.add_argument("--no-add-hs", dest="add_hs", action="store_false",
                        help="keep the molecules as in the file (by default missing "
                             "hydrogens are added with 3D coordinates)")
    parser.add_argument("--embed", action="store_true",
                        help="build 3D coordinates with RDKit's ETKDG (fixed seed) for "
                             "records that are 2D drawings (default: 2D records are refused)")
    parser.add_argument("--max-atoms", type=positive_int, default=DEFAULT_MAX_ATOMS,
                        metavar="N",
                        help="refuse records with more atoms than N, hydrogens included "
                             f"(default {DEFAULT_MAX_ATOMS}: drug-sized molecules; a protein "
                             "has thousands)")


def reading_options(args) -> dict:
    return {"add_hs": args.add_hs, "embed": args.embed, "max_atoms": args.max_atoms}


def add_input_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("inputs", nargs="+", metavar="INPUT",
                        help="molecule files: .sdf .sd .mol .mol2 .pdb .ent .pqr .xyzr "
                             ".smi .smiles (PQR and XYZR give their own radii)")
    add_reading_options(parser)


class Reporter:
    """Messages on stderr: one line per error, notes unless --quiet, and a progress line
    when stderr is a terminal."""

    def __init__(self, quiet: bool = False, stream=None):
        self.quiet = quiet
        self.stream = stream if stream is not None else sys.stderr
        self.show_progress = not quiet and self.stream.isatty()
        self._progress_shown = False
        self._started = None

    def _clear_progress(self):
        if self._progress_shown:
            self.stream.write("\r\033[K")
            self._progress_shown = False

    def error(self, error: RecordError) -> None:
        self._clear_progress()
        print(f"surfalign: {error}", file=self.stream, flush=True)

    def failed(self, errors: list, molecule: Molecule, exc: Exception,
               debug: bool = False) -> None:
        """A record that failed: its one line on stderr and its entry in `errors`."""
        error = engine_error(molecule, exc, debug)
        errors.append(error)
        self.error(error)

    def note(self, text: str) -> None:
        if not self.quiet:
            self._clear_progress()
            print(f"surfalign: {text}", file=self.stream, flush=True)

    def rdkit(self, where: str, lines: list) -> None:
        """RDKit's messages about `where` as one note: the first, and how many more."""
        more = f" (and {len(lines) - 1} more)" if len(lines) > 1 else ""
        self.note(f"{where}: RDKit: {lines[0]}{more}")

    def progress(self, done: int, total: int, name: str) -> None:
        """Shows that `done` of `total` are finished and `name` is being worked on, with
        the time left at the rate so far."""
        if not self.show_progress or total < 2:
            return
        now = time.monotonic()
        if done == 0 or self._started is None:
            self._started = now
        width = 30
        filled = width * done // total
        bar = "#" * filled + "-" * (width - filled)
        left = ""
        if done > 0:
            seconds = (now - self._started) / done * (total - done)
            left = f"  {int(seconds // 60)}:{int(seconds % 60):02d} left"
        # the one being worked on is the next; after the last (a screen's chunks are
        # said once done) there is none, and it is not numbered past the total
        self.stream.write(f"\r\033[K[{bar}] {min(done + 1, total)}/{total} {name[:40]}{left}")
        self.stream.flush()
        self._progress_shown = True

    def done(self) -> None:
        self._clear_progress()


@contextlib.contextmanager
def record_messages(reporter: "Reporter", molecule: Molecule):
    """RDKit's messages while one record is worked on, said as one note naming the record
    when the work succeeds (a failure has its own line); what the record's reading
    already said is not said again. Only this thread's messages: worker threads may be
    perceiving other records meanwhile (`surfalign align`)."""
    with rdkit_messages(own_thread=True) as log:
        yield
    new = [line for line in log.lines if not any(line in w for w in molecule.warnings)]
    if new:
        reporter.rdkit(where_of(molecule), new)


def in_order(pool, work, items: list, window: int):
    """(index, item, work(item), items submitted by then) per item, in input order,
    `window` items in flight on the pool: no barrier between batches (a worker never
    waits for the slowest item of a batch) and only the window's results held at once."""
    from collections import deque
    pending = deque()
    for k, item in enumerate(items):
        while len(pending) < window and k + len(pending) < len(items):
            pending.append(pool.submit(work, items[k + len(pending)]))
        result = pending.popleft().result()
        yield k, item, result, k + 1 + len(pending)


class BatchNotes:
    """RDKit's messages while records are worked on in batches, in flight together (which
    record said a message cannot be told then): said once per batch, as one note naming
    the records taken by then, where = "records {first}-{last}..." (`log`: an
    rdkit_messages block around the work)."""

    def __init__(self, reporter: "Reporter", log, batch: int, total: int, where: str):
        self.reporter, self.log, self.batch, self.total = reporter, log, batch, total
        self.where = where
        self.said, self.first = 0, 1

    def after(self, k: int, taken: int) -> None:
        """After the k-th result (from 0), with `taken` records taken by then."""
        if len(self.log.lines) > self.said and ((k + 1) % self.batch == 0
                                                or k + 1 == self.total):
            new, self.said = self.log.lines[self.said:], len(self.log.lines)
            self.reporter.rdkit(self.where.format(first=self.first, last=taken), new)
            self.first = taken + 1


def error_record(error: RecordError) -> dict:
    return {"source": error.source, "index": error.index, "name": error.name,
            "message": error.message}


def read_records(path, **reading):
    """read_molecules as the command line reads: its errors' advice names the command
    line's options (--embed, --max-atoms), not the Python keywords."""
    return read_molecules(path, front_end="cli", **reading)


def noted_reader(reporter: Reporter):
    """read_records, with what was done to the records said on stderr as they are
    read: each record's warnings, and once per file how many were embedded in 3D and how
    many got hydrogens. Errors pass through unsaid (the caller reports them). For the
    library code that reads files itself (`prepare`, `screen`: their `read`)."""
    def read(path, **reading):
        return _noted(path, read_records(path, **reading), reporter)
    return read


def _noted(path, records, reporter: Reporter):
    # "of N records": of those read, as a record that failed was given no hydrogens
    # and is reported on its own line
    n_records = n_with_h = n_embedded = 0
    for record in records:
        if isinstance(record, (SkippedRecord, RecordError)):
            pass
        else:
            n_records += 1
            n_with_h += record.hydrogens_added > 0
            n_embedded += record.embedded
            for warning in record.warnings:
                reporter.note(f"{where_of(record)}: {warning}")
        yield record
    if n_embedded:
        reporter.note(f"{path}: {_count(n_embedded, n_records)} embedded in 3D with "
                      "ETKDG (fixed seed)")
    if n_with_h:
        reporter.note(f"{path}: hydrogens added with 3D coordinates to "
                      f"{_count(n_with_h, n_records)} (--no-add-hs keeps the file as it is)")


def refuse_repeated_inputs(paths) -> None:
    """A UsageError when a file of `paths` (probes, molecules of a multiple alignment)
    is given twice, said before any is read: its molecules would be aligned twice."""
    try:
        refuse_repeated(paths, "each of its molecules would be read twice")
    except RepeatedInput as e:
        raise UsageError(str(e)) from None


def read_inputs(paths, reporter: Reporter, *, add_hs: bool = True, embed: bool = False,
                max_atoms: Optional[int] = None):
    """All records of all files: (molecules, errors). Errors are reported as they come;
    that hydrogens were added or coordinates embedded is said once per file."""
    molecules, errors = [], []
    read = noted_reader(reporter)
    for path in paths:
        for record in read(path, add_hs=add_hs, embed=embed, max_atoms=max_atoms):
            if isinstance(record, RecordError):
                errors.append(record)
                reporter.error(record)
            else:
                molecules.append(record)
    return molecules, errors


def where_of(molecule: Molecule) -> str:
    """The record a molecule was read from, as every message names it."""
    return record_where(molecule.source, molecule.index, molecule.name)


def _count(n: int, total: int) -> str:
    return f"{n} of {total} records" if total > 1 else "the molecule"


def engine_error(molecule: Molecule, exc: Exception, debug: bool) -> Optional[RecordError]:
    """The RecordError for an exception raised while building a molecule's surface; an
    unexpected exception type (a bug) is re-raised with --debug."""
    if isinstance(exc, MemoryError):
        message = "out of memory while building the surface"
    elif isinstance(exc, (ValueError, RuntimeError)):
        message = one_line(exc)
    elif isinstance(exc, OSError):
        message = cannot_write(exc)
    else:
        if debug:
            raise exc
        message = one_line(f"internal error: {type(exc).__name__}: {exc} (run again with "
                           "--debug for the traceback)")
    return RecordError(molecule.source, molecule.index, molecule.name, message)
