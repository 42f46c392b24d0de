"""The `surfalign` command: one module per subcommand behind this dispatcher.

Each subcommand module has `add_parser(subparsers, common)` and a `run(args) -> int`
(set as the parser's default `run`). Exit status: 0 all done, 1 some records failed
(the others were still written), 2 usage error, unwritable output or no readable input.
"""

from __future__ import annotations

import argparse
import signal
import sys

from .. import __version__
from ..chem import rdkit_messages
from ..files import remove_temporaries
from . import align, demo, multi, points, prepare, screen, surface
from ._common import (EXIT_INTERRUPTED, EXIT_TERMINATED, EXIT_USAGE, ArgumentParser,
                      UsageError, check_threads)

COMMANDS = (surface, points, align, multi, prepare, screen, demo)

DESCRIPTION = """\
Align drug-sized molecules by matching uniform points on their solvent-excluded
surfaces (after Baum & Hege 2006).

example:
  surfalign surface ligands.sdf --mesh-out meshes --json surface.json
  surfalign points ligands.sdf --spacing 2.0 --png pictures --json points.json
  surfalign align crystal_ligand.sdf library.sdf -o aligned.sdf --json align.json
  surfalign prepare library.sdf.gz -o library.surf --conformers 10
  surfalign screen crystal_ligand.sdf library.surf -o hits.sdf --scores scores.csv
  surfalign demo --out demo_out
"""


def build_parser() -> argparse.ArgumentParser:
    parser = ArgumentParser(prog="surfalign", description=DESCRIPTION,
                            formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--version", action="version", version=f"surfalign {__version__}")
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("--quiet", action="store_true",
                        help="no progress, notes or summary table: only the errors "
                             "(stderr) and the outputs asked for (default: a progress line on "
                             "a terminal, notes, and the summary on stdout)")
    common.add_argument("--debug", action="store_true",
                        help="show the full traceback of an unexpected error (default: "
                             "one line)")
    common.add_argument("--overwrite", action="store_true",
                        help="replace output files that exist (by default a file that "
                             "exists stops the run before any work)")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for module in COMMANDS:
        module.add_parser(sub, common)
    return parser


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised where the program is, so that it ends as Ctrl-C does: every
    output being written is removed (`surfalign.files`), none is left half-written."""


def _terminate(signum, frame):
    raise Terminated()


def _rdkit_line(line: str) -> None:
    print(f"surfalign: RDKit: {line}", file=sys.stderr, flush=True)


def main(argv=None) -> int:
    """Runs the command line; returns the exit status."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as e:                  # --help, --version, usage errors
        return e.code if isinstance(e.code, int) else (0 if e.code is None else EXIT_USAGE)
    previous = signal.signal(signal.SIGTERM, _terminate)
    try:
        check_threads(args)
        # RDKit's own messages never reach stderr raw: one line each here, or one line
        # per record where a subcommand collects them (`_common.record_messages`)
        with rdkit_messages(echo=None if args.quiet else _rdkit_line):
            return args.run(args)
    except UsageError as e:
        print(f"surfalign {args.command}: {e}", file=sys.stderr)
        return EXIT_USAGE
    except Terminated:
        print("surfalign: terminated", file=sys.stderr)
        return EXIT_TERMINATED
    except KeyboardInterrupt:
        print("surfalign: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except BrokenPipeError:                  # output piped into head and closed
        return 0
    except Exception as e:                   # a bug: one line unless --debug
        if args.debug:
            raise
        print(f"surfalign {args.command}: internal error: {type(e).__name__}: {e} "
              "(run again with --debug for the traceback)", file=sys.stderr)
        return EXIT_USAGE
    finally:
        signal.signal(signal.SIGTERM, previous)
        remove_temporaries()
