"""surfalign multi: every molecule of the INPUT files in one frame, on the surface regions
they share."""

from __future__ import annotations

import argparse

from .. import __version__
from ..align import prepare_batch, prepare_stream
from ..chem import rdkit_messages, record_where
from ..files import AtomicFile, write_json
from ..multi import multi, multi_defaults
from ..views import sd_record
from ._common import (EXIT_OK, EXIT_SOME_FAILED, HTML_EXTENSIONS, PNG_EXTENSIONS,
                      SDF_EXTENSIONS, BatchNotes, Reporter, UsageError,
                      add_input_options, add_spacing_option, add_surface_hydrogens_option,
                      add_surface_options,
                      add_threads_option, cannot_write, check_outputs, counted, error_record,
                      errors_above, need_file_names, no_readable_input, one_line,
                      preparation_options, print_files, reading_options, read_inputs,
                      refuse_repeated_inputs, where_of)

DESCRIPTION = """\
Aligns all molecules of the INPUT files into one frame, the pivot's, on the surface
regions they share (Baum & Hege 2006: matched surface points identify common regions),
and reports those regions. The scheme: pairwise alignments (every pair up to {all_pairs_max}
molecules, beyond each molecule against {neighbours} others: its nearest by 2D fingerprint and
seeded random ones), the pivot with the highest mean final score (or --pivot), every
molecule placed onto the pivot, then rounds in which each molecule takes, of its poses
onto the pivot and the poses composed through the others' places, the one that agrees
best with all others where they are (mean final score), refined against their points,
until no molecule moves more than {converged_rmsd:g} Å (at most {max_rounds} rounds).

Common regions: connected patches of the pivot's surface points on which at least
--min-support of the molecules (the pivot counted) lie: a point lies on a molecule's
surface when it is within the final score's contact tolerance of that molecule's exact
SES, the normals agree and the chemistry is compatible.
"""

EPILOG = """\
example:
  surfalign multi series.sdf -o aligned.sdf --json multi.json
  surfalign multi a.sdf b.mol2 c.sdf -o aligned.sdf --json multi.json --pivot ligand_7 \\
      --html multi.html --png multi.png

aligned.sdf holds every molecule in the common frame, in input order, with the SD
properties surfalign_pivot (the pivot's name), surfalign_score_to_pivot and
surfalign_score_to_consensus (the final score, similarity in [0, 1], onto the pivot;
the mean of its shared-surface term against the others), surfalign_mean_pair_score and
surfalign_n_pair_scores (the mean final score of its pairwise alignments and over how
many pairs: auto takes the highest as the pivot) and surfalign_region_atoms (1-based
indices of the atoms under the common regions). multi.json: {"pivot", "molecules":
[{"name", "source", "index", "transform", "score_to_pivot", "score_to_consensus",
"mean_pair_score", "n_pair_scores"}], "regions": [{"pivot_points", "support",
"members"}], "errors", "parameters"}; transform is the 4x4
applied to the molecule's input coordinates, a region's support is per pivot point the
fraction of the molecules on it, and members lists per molecule ("molecule": its
position in "molecules") its points on the region and the atoms under them (0-based).
The summary names the pivot with its mean pairwise score and the next highest.
The page and the picture show the pivot's surface coloured by support beside all
molecules overlaid. No existing file is replaced unless --overwrite is given.

exit status: 0 all molecules aligned; 1 some records failed (reported, the rest aligned
and written); 2 usage error, an output that exists or cannot be written, or fewer than
2 usable molecules (then nothing is written).
"""


def add_parser(subparsers, common: argparse.ArgumentParser) -> None:
    defaults = multi_defaults()
    p = subparsers.add_parser(
        "multi", parents=[common], help="align a series of molecules into one frame",
        description=DESCRIPTION.format(**defaults), epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter)
    add_input_options(p)
    p.add_argument("-o", "--out", metavar="OUT.sdf", required=True,
                   help="write every molecule in the common frame as SDF (.sdf or .sd; "
                        "required)")
    p.add_argument("--json", metavar="FILE",
                   help="write the result as JSON to FILE ('-' for standard output; "
                        "default: none)")
    p.add_argument("--pivot", default="auto", metavar="auto|NAME",
                   help="the molecule whose frame is the common one: auto (the highest "
                        "mean pairwise final score) or a molecule's name (default auto; "
                        "the summary says the means either way)")
    p.add_argument("--html", metavar="FILE",
                   help="an interactive page, .html (opens offline): the pivot's surface "
                        "coloured by support and all molecules (default: no page)")
    p.add_argument("--png", metavar="FILE",
                   help="a picture, .png: the consensus surface by support beside the "
                        "overlay (default: none)")
    p.add_argument("--min-support", type=_fraction, default=defaults["min_support"],
                   metavar="F",
                   help="a common region's points lie on at least this fraction of the "
                        f"molecules, the pivot counted (default {defaults['min_support']:g})")
    add_spacing_option(p)
    add_surface_options(p)
    add_surface_hydrogens_option(p)
    add_threads_option(p)
    p.set_defaults(run=run)


def _fraction(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got '{text}'") from None
    if not 0 < value <= 1:
        raise argparse.ArgumentTypeError(f"must be in (0, 1], got {text}")
    return value


def _prepared(molecules, prep: dict, threads: int, reporter: Reporter, errors: list,
              debug: bool) -> list:
    """(molecule, PreparedMolecule) of each molecule that could be prepared, in order; the
    others reported. Streamed (prepare_stream: each batch perceived while the engine
    prepares the one before), the progress line moving per molecule; RDKit's messages
    are said once per batch, naming the records perceived by then."""
    batch = prepare_batch(threads)
    n = len(molecules)
    out = []
    with rdkit_messages() as log:
        stream = prepare_stream(molecules, threads=threads, **prep)
        notes = BatchNotes(reporter, log, batch, n, "records {first}-{last}")
        for k, molecule in enumerate(molecules):
            reporter.progress(k, n, "preparing surfaces")
            p = next(stream)
            notes.after(k, min(n, k + 1 + batch))   # the stream perceives a batch ahead
            if isinstance(p, Exception):
                reporter.failed(errors, molecule, p, debug)
            else:
                out.append((molecule, p))
    reporter.done()
    return out


def _sdf_records(result, reporter) -> str:
    """The molecules placed, one SD record each (views.sd_record: a record that reads back
    only unsanitised carries the note, said here as align says it)."""
    blocks = []
    for k, m in enumerate(result.molecules):
        mol = result.aligned_mol(k)         # its SD properties, set in one place
        notes = []
        blocks.append(sd_record(mol, notes))
        if notes:
            reporter.note(f"{where_of(m.prepared.molecule)}: {notes[0]}")
    return "".join(blocks)


def _rounded(record: dict) -> dict:
    """A molecule's record as the JSON gives it: scores to 6 decimals, the transform
    to 8."""
    out = dict(record, transform=[[round(x, 8) for x in row] for row in record["transform"]])
    for key in ("score_to_pivot", "score_to_consensus", "mean_pair_score"):
        if out[key] is not None:
            out[key] = round(out[key], 6)
    return out


def document(result, errors: list, parameters: dict) -> dict:
    """The JSON document of a run (the contract in the command's help)."""
    return {
        "pivot": result.pivot_molecule.name,
        "molecules": [_rounded(m.to_dict()) for m in result.molecules],
        "regions": [{"pivot_points": r.pivot_points.tolist(),
                     "support": [round(float(s), 6) for s in r.point_support],
                     "members": [member.to_dict() for member in r.members]}
                    for r in result.regions],
        "errors": [error_record(e) for e in errors],
        "parameters": parameters,
    }


def run(args) -> int:
    refuse_repeated_inputs(args.inputs)
    need_file_names(("--html", args.html), ("--png", args.png), ("-o", args.out))
    check_outputs(args, files=[(args.json, None), (args.out, SDF_EXTENSIONS),
                               (args.html, HTML_EXTENSIONS), (args.png, PNG_EXTENSIONS)],
                  inputs=args.inputs)
    prep = preparation_options(args)
    reporter = Reporter(quiet=args.quiet)
    molecules, errors = read_inputs(args.inputs, reporter, **reading_options(args))
    if not molecules:
        raise no_readable_input(errors, "molecule")
    good = _prepared(molecules, prep, args.threads, reporter, errors, args.debug)
    if len(good) < 2:
        raise UsageError(f"a multiple alignment needs at least 2 molecules, "
                         f"{len(good)} could be prepared {errors_above(len(errors))}: "
                         "nothing written")
    names = [m.name for m, _ in good]
    pivot = args.pivot
    if pivot != "auto":
        hits = [k for k, name in enumerate(names) if name == pivot]
        if not hits:
            failed = any(e.name == pivot for e in errors)
            raise UsageError(f"--pivot {pivot}: " + (
                "that molecule could not be prepared (its error is above)" if failed else
                "no molecule of that name (names are the records' titles)"))
        if len(hits) > 1:
            first = good[hits[0]][0]
            reporter.note(f"--pivot {pivot}: {len(hits)} molecules have that name; the first "
                          f"({record_where(first.source, first.index)}) is the pivot")
        pivot = hits[0]

    def progress(stage: str, done: int, total: int) -> None:
        # multi says how many of a stage are done; the line names the one under way,
        # and its clock restarts with each stage
        reporter.progress(min(done, total - 1), total, stage)

    try:
        result = multi([p for _, p in good], pivot=pivot, threads=args.threads,
                       progress=progress, min_support=args.min_support)
    except (ValueError, RuntimeError) as e:
        raise UsageError(one_line(e)) from None
    finally:
        reporter.done()
    molecules = [m for m, _ in good]
    parameters = {**result.parameters, **prep, "rounds": result.rounds,
                  "converged": result.converged, "pairs_aligned": result.n_pairs,
                  "surfalign_version": __version__}
    parameters["pivot"] = args.pivot
    written = {}
    try:
        with AtomicFile(args.out) as sdf:
            sdf.write(_sdf_records(result, reporter))
        written["aligned"] = args.out
        if args.html:
            from ..html import write_multi_html
            write_multi_html(args.html, result)
            written["page"] = args.html
        if args.png:
            from ..pictures import write_multi_png
            write_multi_png(args.png, result)
            written["picture"] = args.png
        if args.json:
            write_json(args.json, document(result, errors, parameters))
            written["record"] = args.json
    except OSError as e:
        raise UsageError(cannot_write(e)) from None
    if args.json != "-" and not args.quiet:
        _print_summary(result, written, given=args.pivot != "auto")
    return EXIT_SOME_FAILED if errors else EXIT_OK


def _pivot_line(result, given: bool) -> str:
    """Why this pivot: given by --pivot, or the highest mean pairwise score; its mean
    and the highest among the others."""
    pivot = result.pivot_molecule
    if pivot.mean_pair_score is None:
        return f"pivot {pivot.name}: " + ("given by --pivot" if given else "auto")
    mean = (f"mean pairwise similarity {pivot.mean_pair_score:.3f} over "
            f"{counted(pivot.n_pair_scores, 'pair')}")
    line = (f"pivot {pivot.name}: given by --pivot; its {mean}" if given else
            f"pivot {pivot.name}: the highest {mean}")
    other = result.runner_up()
    if other is not None:
        line += (f" ({'highest of the others' if given else 'next'}: {other.name}, "
                 f"{other.mean_pair_score:.3f})")
    return line


def _print_summary(result, written: dict, given: bool) -> None:
    n = len(result.molecules)
    state = "converged" if result.converged else "stopped at the round limit"
    print(f"{counted(n, 'molecule')} in the frame of {result.pivot_molecule.name} "
          f"({counted(result.n_pairs, 'pairwise alignment')}, "
          f"{counted(result.rounds, 'consensus round')}, {state})")
    print(_pivot_line(result, given))
    print(f"{'molecule':<28} {'to pivot':>9} {'to consensus':>12}")
    for k, m in enumerate(result.molecules):
        label = (m.name[:20] + " (pivot)") if k == result.pivot else m.name[:28]
        print(f"{label:<28} {m.score_to_pivot:>9.3f} {m.score_to_consensus:>12.3f}")
    min_support = result.parameters["min_support"]
    full = int((result.point_support >= 1 - 1e-9).sum())
    print(f"\ncommon regions: {len(result.regions)} on the pivot's surface, "
          f"{int((result.point_support >= min_support - 1e-12).sum())} of its "
          f"{len(result.point_support)} points on >= {min_support:g} of the molecules, "
          f"{full} on all")
    print_files(written.items())
