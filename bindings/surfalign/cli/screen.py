"""surfalign screen: every molecule of a library aligned onto a query, ranked."""

from __future__ import annotations

import argparse
import csv
import os
import sys
import zlib

from ..chem import UNSANITISED_NOTE, InputError, carries_unsanitised_note, record_where
from ..conformers import MAX_CONFORMERS, NO_CONFORMER_HELP, PRUNE_RMSD
from ..files import AtomicFile, discard_temporary, track_temporary
from ..library import LibraryError
from ..screen import CSV_COLUMNS, DEFAULT_CHUNK, DEFAULT_TOP, Screen, count_molecules
from ._common import (CSV_EXTENSIONS, EXIT_OK, EXIT_SOME_FAILED, EXIT_USAGE, SDF_EXTENSIONS,
                      Reporter, UsageError,
                      add_reading_options, add_spacing_option, add_surface_hydrogens_option,
                      add_surface_options, check_outputs,
                      counted, errors_above, interrupted_status, interruption,
                      need_file_names, noted_reader, one_line, output_name, positive_int,
                      preparation_options, thread_option, whole_number)
from .align import add_matching_options, engine_options

DESCRIPTION = """\
Aligns every molecule of LIBRARY onto QUERY and ranks the library by the final score
(similarity: the weighted mean of its shared-surface, atom-volume and feature-colour
terms, each in [0, 1]; the formula is in `surfalign align --help`). A molecule is
scored by its best alignment over its conformers (consecutive records with the same
name and constitution, as OMEGA writes them, or K generated with --conformers)
and over the query's conformers (the records of the query's first molecule, and K
generated with --query-conformers). --rank-by-tversky ranks (and picks each molecule's conformer) by
the probe-weighted tversky instead: a fragment library against a larger query, where
similarity marks a small fragment down for the query's part it does not cover.

LIBRARY: molecule files (.sdf .mol2 .smi, each also .gz) or prepared libraries
(.surf from `surfalign prepare`, which then only need aligning). The library is read
a chunk of molecules at a time and never held in memory; each chunk's conformers are
prepared and aligned on --threads cores, or, with --scheduler, as a task on a Dask
cluster's workers.
"""

EPILOG = """\
example:
  surfalign screen crystal_ligand.mol2 decoys.mol2.gz -o hits.sdf --scores scores.csv
  surfalign prepare library.smi -o library.surf --conformers 10
  surfalign screen query.sdf library.surf -o hits.sdf --scores scores.csv --top 500
  dask scheduler &   dask worker tcp://HOST:8786 &     (on each machine)
  surfalign screen query.sdf library.surf --scores scores.csv --scheduler tcp://HOST:8786

HITS.sdf: the best pose of each of the --top best molecules, ranked, in the frame of
the query conformer it scored best against (the query file's conformers keep their own
frames; --query-conformers puts the generated ones in the query record's, so the hits
share one), with the SD properties surfalign_screen_rank, surfalign_similarity,
surfalign_tversky, surfalign_surface_similarity, _volume_similarity and
_colour_similarity (similarity's terms), surfalign_score (the paper's), surfalign_rmsd, surfalign_matched,
surfalign_conformer and surfalign_query_conformer, beside its input record's own (a
.surf library stores them). SCORES.csv: one row per library
molecule (rank, name, source, index = 0-based record index of its first record,
conformer = the best one's number from 0, n_conformers, query_conformer, every score,
seconds, error), best first; molecules that could not be scored come last without a
rank. While the screen runs, rows are appended as they finish to SCORES.csv.partial
(unranked, flushed per chunk); at the end, and on Ctrl-C for what was done, SCORES.csv
and HITS.sdf are written whole and ranked and the .partial file is removed (it stays
only when the process is killed outright). No existing file is replaced unless
--overwrite is given.

exit status: 0 every molecule scored; 1 some records failed in this run (the others
are ranked; a .surf library's stored errors, records that failed when it was
prepared, are said again, labelled so, and keep their SCORES.csv rows, but are not
this run's failures);
2 usage error, an unusable query, an output that exists or cannot be written, or no
readable library molecule; 130 interrupted by Ctrl-C, 143 by SIGTERM (the outputs
hold what was done, ranked: the summary says it was interrupted, and stderr names
the files that hold only those molecules; SCORES.csv keeps its columns).
"""


def add_parser(subparsers, common: argparse.ArgumentParser) -> None:
    p = subparsers.add_parser(
        "screen", parents=[common], help="rank a library by its alignment onto a query",
        description=DESCRIPTION, epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("query", metavar="QUERY",
                   help="molecule file whose first molecule (and its conformers) is the query")
    p.add_argument("library", nargs="+", metavar="LIBRARY",
                   help="molecule files (.sdf .mol2 .smi, also .gz) or .surf libraries")
    p.add_argument("-o", "--out", metavar="HITS.sdf",
                   help="write the best poses of the top molecules, ranked, as SDF "
                        "(default: none)")
    p.add_argument("--scores", metavar="SCORES.csv",
                   help="write one row per library molecule, ranked ('-': standard "
                        "output, at the end, with no summary; default: none)")
    p.add_argument("--top", type=whole_number(0), default=DEFAULT_TOP, metavar="N",
                   help=f"poses written to HITS.sdf (default {DEFAULT_TOP})")
    p.add_argument("--conformers", type=whole_number(0, MAX_CONFORMERS), default=0,
                   metavar="K",
                   help="generate K conformers per library molecule (seeded ETKDG, "
                        f"RMSD-pruned; {NO_CONFORMER_HELP}; default 0: the records' own)")
    p.add_argument("--query-conformers", type=whole_number(0, MAX_CONFORMERS), default=0,
                   metavar="K",
                   help="generate K conformers of the query and add them to its own "
                        "(the records of its first molecule: a crystal conformation is "
                        f"kept, and a generated one within {PRUNE_RMSD:g} Å RMSD of it left out); "
                        "hits on a generated one are placed in the query record's frame "
                        "(default 0: its own alone)")
    p.add_argument("--threads", type=thread_option, default=0, metavar="W",
                   help="cores used at once (default 0: every core; with --scheduler, "
                        "per task, default 1); the ranking is the same for any W")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="run on a Dask cluster: the scheduler's address, "
                        "tcp://HOST:PORT (needs dask.distributed: pip install "
                        "'surfalign[cluster]'; default: this machine)")
    p.add_argument("--chunk", type=positive_int, default=DEFAULT_CHUNK, metavar="N",
                   help=f"library molecules per chunk (a task on a cluster; default "
                        f"{DEFAULT_CHUNK})")
    add_spacing_option(p, library_note=True)
    add_surface_options(p, library_note=True)
    add_surface_hydrogens_option(p, library_note=True)
    add_reading_options(p)
    add_matching_options(p)
    p.set_defaults(run=run)


class _Partial:
    """SCORES.csv.partial: the rows as they finish, unranked, flushed per chunk. Only a
    process killed outright leaves it: every way out of the command line removes it
    (a temporary of the run, surfalign.files), an internal error's too, which left it
    to refuse the next run ("SCORES.csv.partial: it exists")."""

    def __init__(self, path: str):
        self.path = path
        self.file = open(path, "w", newline="", encoding="utf-8")
        track_temporary(path)
        self.writer = csv.writer(self.file)
        self.writer.writerow(CSV_COLUMNS)

    def add(self, hits) -> None:
        self.writer.writerows(h.csv_row() for h in hits)
        self.file.flush()

    def remove(self) -> None:
        self.file.close()
        discard_temporary(self.path)


def _holds_more_molecules(path: str) -> bool:
    """Whether a query file holds a record after its first molecule (its first record
    and the records after it with the same name), as align says of its reference."""
    from ..chem import read_molecules
    from ..conformers import conformer_groups
    # read as it is (no hydrogens, no embedding): only the records' names matter
    groups = conformer_groups(read_molecules(path, add_hs=False, embed=False))
    try:
        return next(groups, None) is not None and next(groups, None) is not None
    finally:
        groups.close()


def write_scores(path: str, result) -> None:
    """SCORES.csv: a row per molecule of the ScreenResult, in its order ('-': standard
    output)."""
    def rows(file) -> None:
        writer = csv.writer(file)
        writer.writerow(CSV_COLUMNS)
        writer.writerows(h.csv_row() for h in result.hits)
    if path == "-":
        rows(sys.stdout)
        sys.stdout.flush()
        return
    with AtomicFile(path, newline="") as f:
        rows(f.file)


def write_hits(path: str, result, top: int, reporter=None) -> bool:
    """HITS.sdf: the poses of the best `top`; not written (False) without a pose. A
    pose that reads back only unsanitised carries the note (views.sd_record), said to
    the reporter as align says it."""
    hits = [hit for hit in result.top(top) if hit.pose is not None]
    if hits:
        with AtomicFile(path) as f:
            for hit in hits:
                block = hit.sdf_block()
                f.write(block)
                if reporter is not None and carries_unsanitised_note(block):
                    reporter.note(f"{record_where(hit.source, hit.index, hit.name)}: "
                                  f"{UNSANITISED_NOTE}")
    return bool(hits)


def _write_outputs(args, result, reporter=None) -> dict:
    written = {}
    if args.scores:
        write_scores(args.scores, result)
        written["scores"] = args.scores
    if args.out and write_hits(args.out, result, args.top, reporter):
        written["hits"] = args.out
    return written


def run(args) -> int:
    # to standard output the ranked rows go at the end: no file streams them meanwhile
    partial = args.scores + ".partial" if args.scores and args.scores != "-" else None
    need_file_names(("-o", args.out))
    if args.out and args.top == 0:
        raise UsageError(f"-o {args.out} with --top 0 would hold no pose: give --top N "
                         "(N >= 1), or leave -o out for the scores alone")
    inputs = [args.query, *args.library]
    if partial and os.path.lexists(partial) and not args.overwrite:
        # not a file the user named: only a screen killed outright leaves it (_Partial)
        raise UsageError(f"cannot write {args.scores}: {partial} exists, the unranked "
                         "rows of a screen killed before it could rank them; move it "
                         "away to keep them, or give --overwrite")
    check_outputs(args, files=[(args.out, SDF_EXTENSIONS), (args.scores, CSV_EXTENSIONS),
                               (partial, None)], inputs=inputs)
    # those given: a .surf library brings its own, and one given that differs is refused
    prep = preparation_options(args)
    reporter = Reporter(quiet=args.quiet)
    scheduler = args.scheduler
    if scheduler:
        try:
            import distributed  # noqa: F401
        except ImportError:
            raise UsageError("--scheduler needs dask.distributed: pip install "
                             "'surfalign[cluster]' (or 'dask[distributed]')") from None
    try:
        screen = Screen(args.query, args.library, top=args.top, conformers=args.conformers,
                        query_conformers=args.query_conformers, threads=args.threads,
                        scheduler=scheduler, chunk=args.chunk, add_hs=args.add_hs,
                        embed=args.embed, max_atoms=args.max_atoms,
                        read=noted_reader(reporter), front_end="cli", **prep,
                        **engine_options(args))
    except InputError as e:
        raise UsageError(f"query {e}") from None
    except (LibraryError, ValueError, RuntimeError) as e:
        raise UsageError(one_line(e)) from None
    for note in screen.query_notes:
        reporter.note(f"query {note}")
    if len(screen.query) > 1:
        reporter.note(f"query {screen.query_name}: {len(screen.query)} conformers; each "
                      "library molecule is scored on the query conformer it fits best")
    for note in screen.library_notes:
        reporter.note(note)
    if _holds_more_molecules(args.query):
        reporter.note(f"query {args.query}: the file holds more molecules; only the first "
                      f"({screen.query_name}, with its conformers) is the query")
    # counting reads every file once more: only for a progress line
    total = count_molecules(args.library) if reporter.show_progress else 0
    stream = _Partial(partial) if partial else None
    done = 0
    interrupted = 0
    broken = None                   # the error that stopped the run part way, if any
    stored = {}                     # library -> its stored errors met, said at the end

    def said(error) -> None:
        library = screen.is_stored(error)
        if library:
            stored.setdefault(library, []).append(error)
        else:
            reporter.error(error)
    try:
        for chunk in screen.run():
            for error in chunk.read_errors:
                said(error)
            for error in chunk.errors:
                reporter.error(error)
            for note in chunk.notes:
                reporter.note(note)
            if stream:
                stream.add(chunk.hits)
            done += sum(h.n_records for h in chunk.hits)
            if total:
                reporter.progress(min(done, total), total, chunk.hits[-1].name
                                  if chunk.hits else "")
    except KeyboardInterrupt as e:      # Ctrl-C, or SIGTERM (the CLI's Terminated)
        interrupted = interrupted_status(e)
    except (LibraryError, RuntimeError, OSError, zlib.error) as e:
        # a library that breaks part way (a damaged .surf or .gz, a lost cluster): said
        # in one line naming the chunk that could not be read, and what was done (the
        # chunks before it, all given) is still ranked and written, as after Ctrl-C
        broken = one_line(e)
        if screen.read_stopped_at:
            broken = f"{screen.read_stopped_at}: {broken}"
    finally:
        reporter.done()
    for error in screen.read_errors_left():
        said(error)
    _say_stored(stored, reporter)
    result = screen.result()
    # the rows of records that failed are hits without a rank: a screen that scored no
    # molecule wrote nothing (exit 2), not a SCORES.csv of errors alone
    if not any(h.rank is not None for h in result.hits):
        if stream:
            stream.remove()
        if interrupted:
            print("surfalign screen: interrupted before any library molecule was scored: "
                  "nothing written", file=sys.stderr)
            return interrupted
        raise UsageError(f"{broken}: nothing written" if broken else
                         f"no readable library molecule {errors_above(len(result.errors))}: "
                         "nothing written")
    if broken:
        print(f"surfalign screen: error: {broken}", file=sys.stderr)
    try:
        written = _write_outputs(args, result, reporter)
    except OSError as e:
        raise UsageError(f"cannot write: {e.strerror or e}") from None
    if stream:
        stream.remove()
    # what stopped the run, as the summary and the stderr line say it
    by = interruption(interrupted) if interrupted else ""
    if not args.quiet and args.scores != "-":   # stdout holds the CSV alone
        _print_summary(result, written, screen, by)
    if interrupted:
        # SCORES.csv keeps its columns (other tools read it): this line says it is partial
        held = " and ".join(map(output_name, written.values()))
        print(f"surfalign screen: interrupted after {len(result.hits)} library molecules; "
              f"{held or 'no output'} {'hold' if len(written) > 1 else 'holds'} only "
              "those, ranked (the rest of the library was not screened)", file=sys.stderr)
        return interrupted
    if broken:
        print(f"surfalign screen: stopped after {len(result.hits)} library molecules; the "
              "outputs hold those, ranked", file=sys.stderr)
        return EXIT_USAGE
    # this run's failures only, as `prepare` counts them: a library's stored errors
    # are said again by every screen of it, which would otherwise all exit 1
    return EXIT_SOME_FAILED if screen.failed_here(result) else EXIT_OK


# A library's stored errors said one line each up to this many, else in one line.
_STORED_LINES = 5


def _say_stored(stored: dict, reporter) -> None:
    """The errors .surf libraries stored when they were prepared (their records that
    failed then), labelled so: none is a failure of this screen."""
    for library, errors in stored.items():
        if len(errors) <= _STORED_LINES:
            for error in errors:
                reporter.error(f"{error} (stored when {library} was prepared)")
        else:
            reporter.error(f"{library}: {len(errors)} errors stored when it was prepared "
                           f"(its records that failed then: first {errors[0]})")


def _print_summary(result, written: dict, screen, interrupted_by: str = "") -> None:
    """The summary on stdout; interrupted_by: what stopped the run part way (Ctrl-C,
    SIGTERM), said in its first line: the ranking is of the molecules done."""
    ranked = [h for h in result.hits if h.rank is not None]
    rate = screen.n_conformers * len(screen.query) / result.seconds if result.seconds else 0
    stopped = f" (interrupted: the molecules done before {interrupted_by})" \
        if interrupted_by else ""
    print(f"query: {result.query_name} ({counted(result.n_query_conformers, 'conformer')}); "
          f"{counted(len(ranked), 'molecule')} ranked, "
          f"{counted(screen.n_conformers, 'conformer')} in {result.seconds:.1f} s "
          f"({rate:.1f} alignments/s){stopped}")
    print(f"{'rank':>5} {'name':<28} {'simil.':>7} {'tversky':>7} {'conf':>4}")
    for hit in ranked[:10]:
        print(f"{hit.rank:>5} {hit.name[:28]:<28} {hit.similarity:>7.3f} "
              f"{hit.tversky:>7.3f} {hit.conformer:>4}")
    for label, key in (("scores:", "scores"), ("hits:", "hits")):
        if key in written:
            print(f"{label:<8} {written[key]}")
