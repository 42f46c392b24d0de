"""surfalign prepare: a molecule library prepared once into a .surf file for screens."""

from __future__ import annotations

import argparse
import os

from ..conformers import MAX_CONFORMERS, NO_CONFORMER_HELP
from ..library import (DEFAULT_CHUNK, FORMAT_VERSION, SUFFIXES, Library, LibraryError,
                       LibraryLocked, input_library, prepare_library, refuse_new_inputs)
from ..files import RepeatedInput
from ._common import (EXIT_OK, EXIT_SOME_FAILED, Reporter, UsageError, add_reading_options,
                      add_spacing_option, add_surface_hydrogens_option,
                      add_surface_options, add_threads_option, check_outputs,
                      counted, errors_above,
                      need_ending, noted_reader, positive_int, preparation_options,
                      whole_number)

DESCRIPTION = f"""\
Prepares every molecule of the LIBRARY files once (SES mesh, uniform surface points and
their chemistry: what an alignment needs) and stores them in LIB.surf, an HDF5 file
(format version {FORMAT_VERSION}, described in docs/library.md) with each conformer's
mol block, name, source file, record index and conformer number, and the preparation
options' fingerprint. `surfalign screen QUERY LIB.surf` then only aligns.

Consecutive records with the same name (and constitution: heavy atoms and their bonds)
are conformers of one molecule (or its protonation states); --conformers K replaces them by K seeded ETKDG
conformers (RMSD-pruned) of the first. The file is written a chunk of molecules at a
time and flushed: an interrupted run (Ctrl-C, a crash) loses nothing already written,
and running the same command again continues where it stopped (records the file holds
are skipped). A record that cannot be read or prepared is reported on one line, stored
as an error and skipped.

A .surf input (on its own) is a library prepared again: its stored conformers, read
from their mol blocks (coordinates to the mol block's 4 decimals, hydrogens as stored),
are prepared with this surfalign and the options given, each keeping its name, source,
record index, molecule and conformer number; its stored errors are carried over. That
is how a library of an earlier surfalign is upgraded, or prepared with other options
(--no-surface-hydrogens, --spacing), without generating its conformers again; the
reading options and --conformers do not apply.
"""

EPILOG = """\
example:
  surfalign prepare actives.mol2.gz decoys.mol2.gz -o dude.surf --threads 2
  surfalign prepare library.smi -o library.surf --conformers 10
  surfalign prepare old.surf -o heavy.surf --no-surface-hydrogens

LIB.surf that exists is continued (with the same options and --conformers, else the
run stops before any work): the same command again finishes an interrupted run; a
LIBRARY file it holds no record of is added only with --append (a mistyped -o would
merge two libraries); --overwrite starts it afresh.

exit status: 0 no record failed in this run; 1 some records failed in this run (each
reported and stored as an error; a .surf input's stored errors, carried over into the
new library, count as this run's), the others prepared: records a continued run skips as
stored, an earlier run's errors among them, are not this run's (the summary counts them,
"N errors in all"); 2 usage error, an output that cannot be written, or no readable
record.
"""



def add_parser(subparsers, common: argparse.ArgumentParser) -> None:
    p = subparsers.add_parser(
        "prepare", parents=[common], help="prepare a molecule library into a .surf file",
        description=DESCRIPTION, epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("inputs", nargs="+", metavar="LIBRARY",
                   help="molecule files: .sdf .mol2 .smi (each also .gz); or one .surf "
                        "library, whose conformers are prepared again")
    p.add_argument("-o", "--out", required=True, metavar="LIB.surf",
                   help="the prepared library to write or continue (.surf; required)")
    p.add_argument("--conformers", type=whole_number(0, MAX_CONFORMERS), default=0,
                   metavar="K",
                   help="generate K conformers per molecule (seeded ETKDG, RMSD-pruned; "
                        f"{NO_CONFORMER_HELP}; "
                        "default 0: the records' own, consecutive records with one name "
                        "being conformers of one molecule)")
    p.add_argument("--append", action="store_true",
                   help="add LIBRARY files that LIB.surf holds no record of to it "
                        "(default: off, such a file stops the run before any work)")
    p.add_argument("--chunk", type=positive_int, default=DEFAULT_CHUNK, metavar="N",
                   help=f"molecules prepared and written at a time (default {DEFAULT_CHUNK})")
    add_spacing_option(p)
    add_surface_options(p)
    add_surface_hydrogens_option(p)
    add_threads_option(p)
    add_reading_options(p)
    p.set_defaults(run=run)


def run(args) -> int:
    need_ending(args.out, SUFFIXES, "a prepared library")
    prep = preparation_options(args)
    reporter = Reporter(quiet=args.quiet)
    try:
        again, conformers = input_library(args.inputs, args.conformers, args.out)
    except LibraryError as e:
        raise UsageError(str(e)) from None
    resume = os.path.exists(args.out) and not args.overwrite
    if resume:
        try:
            with Library(args.out) as lib:
                stored, molecules = len(lib), lib.n_molecules()
                try:            # said before the note that it is continued; a UsageError
                    lib.check_continuable(prep, conformers, "cli")
                except LibraryError as e:   # passes the outer except
                    raise UsageError(str(e)) from None
            if not args.append and again is None:    # a .surf input is its own rows
                try:
                    refuse_new_inputs(args.out, args.inputs, "cli")
                except LibraryError as e:
                    raise UsageError(str(e)) from None
        except LibraryLocked as e:
            raise UsageError(str(e)) from None
        except LibraryError as e:
            raise UsageError(f"cannot continue {e} (--overwrite replaces it)") from None
        reporter.note(f"{args.out} exists: continuing it ({counted(molecules, 'molecule')}, "
                      f"{counted(stored, 'conformer')} stored; --overwrite starts afresh)")
    else:
        check_outputs(args, files=[(args.out, None)], inputs=args.inputs)
        if os.path.exists(args.out):
            try:            # --overwrite: not from under a run writing it
                Library(args.out).close()
            except LibraryLocked as e:
                raise UsageError(str(e)) from None
            except LibraryError:
                pass
            os.remove(args.out)
    n_errors = 0

    def on_error(error):
        nonlocal n_errors
        n_errors += 1
        reporter.error(error)

    def progress(done, total):
        if total:
            reporter.progress(done, total, f"{done} records")

    try:
        counts = prepare_library(
            args.inputs, args.out, conformers=args.conformers, threads=args.threads,
            chunk=args.chunk, add_hs=args.add_hs, embed=args.embed,
            max_atoms=args.max_atoms, on_error=on_error, on_note=reporter.note,
            append=args.append, front_end="cli",
            progress=progress if reporter.show_progress else None,
            read=noted_reader(reporter), **prep)
    except (LibraryError, RepeatedInput) as e:
        raise UsageError(str(e)) from None
    except KeyboardInterrupt:
        reporter.done()
        if os.path.exists(args.out):
            reporter.note(f"{args.out} holds every chunk finished before the interruption; "
                          "run the same command again to continue")
        raise
    reporter.done()
    if not counts["conformers"] and not counts["skipped"] and not counts["stored_conformers"]:
        # prepare_library removed the file it created, holding no molecule
        raise UsageError(f"no record could be prepared {errors_above(n_errors)}: "
                         "nothing written")
    size = os.path.getsize(args.out)
    stored, failed = counts["stored_conformers"], counts["stored_errors"]
    if not args.quiet:
        skipped = f", {counted(counts['skipped'], 'record')} already stored" \
            if counts["skipped"] else ""
        print(f"{args.out}: {counted(counts['molecules'], 'molecule')}, "
              f"{counted(counts['conformers'], 'conformer')} added{skipped}, "
              f"{counted(counts['errors'], 'error')}; {counted(stored, 'conformer')}"
              + (f" and {counted(failed, 'error')}" if failed and failed != counts["errors"]
                 else "")
              + f" in all, {size / 1e6:.1f} MB "
              f"({size / max(stored, 1) / 1e3:.1f} kB per conformer)")
    # the status says what this run did, as its error lines do: a continued run that
    # adds files, or skips what is stored, did not fail an earlier run's records (the
    # summary above counts them, and every screen of the library reports them)
    return EXIT_SOME_FAILED if counts["errors"] else EXIT_OK
