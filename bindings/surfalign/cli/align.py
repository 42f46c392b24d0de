"""surfalign align: every molecule of PROBES placed onto the first molecule of REFERENCE."""

from __future__ import annotations

import argparse
import os
import sys
import time

from .. import __version__
from ..align import DEFAULT_TOP, Aligner, align_defaults, prepare, prepare_batch, prepare_many
from ..chem import RecordError, rdkit_messages
from ..files import AtomicFile, write_json
from ..views import PointsCsv, reference_mesh_colors, sdf_block, write_colored_meshes
from ._common import (CSV_EXTENSIONS, EXIT_OK, EXIT_SOME_FAILED, HTML_EXTENSIONS, PNG_EXTENSIONS,
                      SDF_EXTENSIONS, BatchNotes, OnOff, Reporter, UsageError,
                      add_reading_options, add_spacing_option, add_surface_hydrogens_option,
                      add_surface_options,
                      add_threads_option, cannot_write, check_outputs, counted, error_record,
                      in_order, interrupted_status, need_file_names, no_readable_input,
                      one_line, output_name, planned_files, positive_int, preparation_options,
                      print_files,
                      read_inputs, refuse_repeated_inputs,
                      read_records, reading_options, record_messages,
                      signals_held, where_of,
                      whole_number)

DESCRIPTION = """\
Aligns every molecule of PROBES onto the first molecule of REFERENCE by matching
uniform points on their solvent-excluded surfaces (Baum & Hege 2006): surface points
with their chemistry (donor, acceptor, charge, aromatic, apolar), electrostatic and
lipophilicity potentials and shape index; starts from small common substructures of
the skeletons, greedy point matching with rigid refits, the best distinct poses kept.
Each pose is then fitted onto the reference's exact SES (point to plane, on the matched
region only), climbed on the overlap of its heavy atoms' volumes and features (the
climbed pose is a second candidate), and the poses are ranked by the final score
  similarity = (w_s·S_surface + w_v·S_volume + w_c·S_colour) / (w_s + w_v + w_c)
  tversky    = the same of the three Tversky forms
(w = --surface-score-weight, --volume-score-weight, --colour-score-weight). Surface,
from the shared surface area I = min(Σ a·(1 − (d/τ)²)₊·max(0, cos θ)·[chemistry
compatible], A_probe, A_ref) over the probe's points (area a, distance d to the
reference's SES, θ between the normals, τ = --contact-tolerance):
  S = I / (A_probe + A_ref − I)   Tversky I / (β·A_probe + (1 − β)·A_ref)
(β = --tversky-probe-weight). Volume: every heavy atom a Gaussian of radius 1.7 Å
(Grant & Pickup), O the overlap integral:
  S = O_PR / (O_PP + O_RR − O_PR)   Tversky O_PR / (β·O_PP + (1 − β)·O_RR)
Colour: the same of Gaussians on the surface atoms that are donor-like (donors, polar
H, cations), acceptor-like (acceptors, anions) or aromatic, each overlapping its own
kind; left out of the mean when a molecule's chemistry is unknown or neither has a
feature. similarity is in [0, 1] and symmetric in form (rank a library against one
query), but its surface term is measured from the probe's points onto the reference's
surface only, so aligning B onto A can score a few hundredths from A onto B; tversky
is probe-weighted (fragment searches; --rank-by-tversky orders the poses by it): with
the default β (--tversky-probe-weight, near 1) it is ROCS's FitTversky (is the probe
in the reference?), with --tversky-probe-weight 0.05 its RefTversky (is the reference
in the probe?).
Rank by similarity to find molecules like the reference, by tversky to place fragments.
Every term is in the JSON, and surface_rmsd, the RMS distance d over the points that
share surface. The paper's score k/min(|P|,|Q|)·exp(−α·rmsd) over the k
matched point pairs stays in the output as score.
"""

EPILOG = """\
example:
  surfalign align crystal_ligand.sdf library.sdf -o aligned.sdf --json align.json --top 3
  surfalign align crystal_ligand.sdf fragment.sdf --html view.html --png view.png

view.html is one page that opens offline (plotly embedded): both surfaces with the
matched regions in the same colours on both, the reference and the placed probe as
sticks, a menu of the poses and a switch between opaque and see-through surfaces;
view.png shows the same for a slide; --ply-dir writes the coloured meshes for PyMOL,
ChimeraX or MeshLab (the reference's once, in the colour each of its regions gives a
probe region matched to it; per pose the placed probe's) and --points-csv every point
with its chemistry, its nearest atom (atom_index: 0-based), its match partner (partner:
the other molecule's point) and the record it belongs to (probe, source, index: 0-based).

aligned.sdf holds each probe in the reference frame (up to K poses with --top K, best
first) with the SD properties surfalign_similarity, surfalign_tversky (the final
score), surfalign_surface_similarity, _volume_similarity and _colour_similarity (its
terms), surfalign_score (the paper's), surfalign_rmsd (Å, over the matched point pairs),
surfalign_matched (matched pairs) and surfalign_rank. align.json lists per
probe the poses with their 4x4 transforms (applied to the probe's input coordinates)
and the matched (reference point, probe point) pairs. Only the first record of
REFERENCE is used (said when it has more). No existing file is replaced: an output that
exists stops the run before any work, unless --overwrite is given.

exit status: 0 all probes aligned; 1 some probes failed (the others are still written,
each failure is in "errors" and on one stderr line); 2 usage error, an output that
cannot be written or exists, an unusable reference, or no readable probe (then nothing
is written); 130 interrupted by Ctrl-C, 143 by SIGTERM: every output asked for is
written whole with the probes done by then (the JSON's "complete" is false; stderr
says how many and which files hold them), nothing when none was done.
"""

# The engine's options the command line sets under its own names.
_OWN = {"top_k"}


def _engine_defaults() -> dict:
    try:
        return align_defaults()
    except RuntimeError:            # a build without the alignment stage: no options
        return {}


def _engine_help() -> dict:
    """Per engine option, the help text with its unit, from the engine's option table."""
    from .. import _engine
    return {name: (text, unit) for name, (text, unit) in _engine.align_option_help().items()}


def add_parser(subparsers, common: argparse.ArgumentParser) -> None:
    p = subparsers.add_parser(
        "align", parents=[common], help="align probe molecules onto a reference",
        description=DESCRIPTION, epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("reference", metavar="REFERENCE",
                   help="molecule file whose first molecule is the reference")
    p.add_argument("probes", nargs="+", metavar="PROBES",
                   help="molecule files; every molecule in them is aligned")
    p.add_argument("-o", "--out", metavar="OUT.sdf",
                   help="write the aligned probes as SDF (a name ending in .sdf or .sd) "
                        "with score properties (default: no SDF)")
    p.add_argument("--json", metavar="FILE",
                   help="write the results as JSON to FILE ('-' for standard output; "
                        "default: no JSON)")
    p.add_argument("--html", metavar="FILE",
                   help="an interactive page, .html (opens offline): both surfaces with the "
                        "matched regions coloured, both molecules as sticks, a menu of the "
                        "poses (default: no page)")
    p.add_argument("--png", metavar="FILE",
                   help="a picture, .png, of the matched regions on both surfaces and the "
                        "placed probe (the best poses of up to 6 probes; default: none)")
    p.add_argument("--ply-dir", metavar="DIR",
                   help="write into DIR (created if needed) the reference's mesh once and "
                        "per pose the probe's mesh in the reference frame, as PLY with the "
                        "matched regions coloured (default: no meshes)")
    p.add_argument("--points-csv", metavar="FILE",
                   help="write every surface point of every pose with its properties and "
                        "its match partner as CSV (default: none)")
    p.add_argument("--score-only", action="store_true",
                   help="score each probe where it lies, in the reference's frame (a "
                        "docked pose, another tool's overlay, crystal ligands in a "
                        "common frame), with no search and no fit: one pose per probe, "
                        "its every score, as ROCS's -scoreonly (default: each probe searched "
                        "for its best poses)")
    p.add_argument("--top", type=positive_int, default=DEFAULT_TOP, metavar="K",
                   help=f"distinct poses kept per probe, at most: those the final "
                        f"score ranks; at least K candidates are refined (as "
                        f"--refine-starts), so a larger K also searches deeper and its "
                        f"best pose may beat --top 1's (default {DEFAULT_TOP})")
    add_spacing_option(p)
    add_surface_options(p)
    add_surface_hydrogens_option(p)
    add_threads_option(p)
    add_reading_options(p)
    add_matching_options(p)
    p.set_defaults(run=run)


def add_matching_options(p: argparse.ArgumentParser) -> None:
    """The engine's matching options, each as --name-with-dashes, with the engine's
    defaults and help (align and screen take the same)."""
    engine = p.add_argument_group(
        "matching options", "The engine's; the default shown with each was tuned on\n"
        "kinase, macrodomain, protease and FEP+ ligand sets at 2 Å spacing.")
    defaults = _engine_defaults()
    helps = _engine_help() if defaults else {}
    for name, default in defaults.items():
        if name in _OWN:
            continue
        flag = "--" + name.replace("_", "-")
        helptext, unit = helps[name]
        if isinstance(default, bool):
            engine.add_argument(flag, dest=f"opt_{name}", default=None,
                                action=OnOff,
                                help=f"{helptext} (default {'on' if default else 'off'})")
        else:
            engine.add_argument(flag, dest=f"opt_{name}", default=None,
                                type=whole_number(None) if isinstance(default, int)
                                else float,
                                metavar=name.split("_")[-1][0].upper(),
                                help=f"{helptext} (default {default:g}"
                                     f"{' ' + unit if unit else ''})")


def engine_options(args) -> dict:
    """The matching options given on the command line (the rest stay the engine's),
    checked by the engine: one out of range is a usage error before any work, as
    surfalign-engine says it, not a fault of the first molecule aligned."""
    from .. import _engine
    given = {k[4:]: v for k, v in vars(args).items() if k.startswith("opt_") and v is not None}
    if given:
        try:
            _engine.align_defaults(**given)
        except (ValueError, TypeError) as e:
            raise UsageError(one_line(e)) from None
    return given


def _first_record(path: str, args) -> tuple:
    """(the first record of the reference file, whether the file holds more)."""
    records = read_records(path, **reading_options(args))
    first = next(records, None)
    if first is None:
        return RecordError(path, None, None, "no molecule in the file"), False
    more = next(records, None) is not None
    records.close()
    return first, more


def _molecule_record(molecule, prepared) -> dict:
    return {"name": molecule.name, "source": molecule.source, "index": molecule.index,
            "n_atoms": molecule.n_atoms, "n_points": prepared.n_points,
            "area": prepared.area, "hydrogens_added": molecule.hydrogens_added,
            "embedded": molecule.embedded}


class _Views:
    """The poses the HTML page and the PNG picture show: the poses of the HTML_PROBES
    best-scoring probes, at most HTML_POSES in all (their prepared surfaces are kept,
    the others' dropped as the run goes on)."""

    HTML_PROBES = 12
    HTML_POSES = 24

    def __init__(self):
        self.kept = []              # (best score, order, alignments), best first
        self.n_probes = 0

    def add(self, alignments) -> None:
        if not alignments:
            return
        self.n_probes += 1
        self.kept.append((alignments[0].similarity, self.n_probes, alignments))
        self.kept.sort(key=lambda item: (-item[0], item[1]))
        del self.kept[self.HTML_PROBES:]

    def html_poses(self) -> list:
        return [a for _, _, alignments in self.kept for a in alignments][:self.HTML_POSES]

    def picture_poses(self) -> list:
        if len(self.kept) == 1:
            return list(self.kept[0][2])
        return [alignments[0] for _, _, alignments in self.kept]

    def note(self) -> str:
        shown = len({id(a.probe) for a in self.html_poses()})
        poses = sum(len(alignments) for _, _, alignments in self.kept)
        if self.n_probes > shown:
            return (f"The page shows the {shown} best-scoring of the {self.n_probes} "
                    "aligned probes.")
        if poses > self.HTML_POSES:
            return f"The page shows the first {self.HTML_POSES} of the {poses} poses."
        return ""


def _check_outputs(args) -> None:
    """Every output can be written and none exists (unless --overwrite), or a
    UsageError before any work."""
    need_file_names(("--html", args.html), ("--png", args.png),
                    ("--points-csv", args.points_csv), ("-o", args.out))
    check_outputs(args, files=[(args.json, None), (args.out, SDF_EXTENSIONS),
                               (args.html, HTML_EXTENSIONS), (args.png, PNG_EXTENSIONS),
                               (args.points_csv, CSV_EXTENSIONS)],
                  directories=[args.ply_dir], inputs=[args.reference, *args.probes])


def _reference_record(args, reporter: Reporter):
    """The reference's record, with what was done to it said on stderr."""
    record, more = _first_record(args.reference, args)
    if isinstance(record, RecordError):
        raise UsageError(f"reference {record}")
    where = f"reference {where_of(record)}"
    if more:
        reporter.note(f"{where}: the file holds more records; only this first one is used")
    if record.hydrogens_added:
        reporter.note(f"{where}: {record.hydrogens_added} hydrogens added with 3D "
                      "coordinates (--no-add-hs keeps the file as it is)")
    if record.embedded:
        reporter.note(f"{where}: embedded in 3D with ETKDG (fixed seed)")
    for warning in record.warnings:
        reporter.note(f"{where}: {warning}")
    return record, more


def _reference(args, record, prep: dict, options: dict):
    t0 = time.perf_counter()
    try:
        reference = prepare(record, **prep)
        aligner = Aligner(reference, top=args.top, **options)
    except (ValueError, RuntimeError) as e:
        raise UsageError(f"reference {where_of(record)}: {one_line(e)}") from None
    return reference, aligner, time.perf_counter() - t0


class _Meshes:
    """The PLY files of --ply-dir, all named before any work: the reference's mesh once
    (written with the first pose) and per probe and rank the placed probe's."""

    def __init__(self, args, reference_name: str, molecules):
        names = [f"{reference_name}_reference"] + [
            f"{m.name}_pose{rank}" for m in molecules for rank in range(1, args.top + 1)]
        paths = planned_files(args.ply_dir, ".ply", names, args.overwrite,
                              taken=[args.out, args.json, args.html, args.png,
                                     args.points_csv])
        self.reference_path = paths[0]
        self._paths = dict(zip([(id(m), rank) for m in molecules
                                for rank in range(1, args.top + 1)], paths[1:]))
        self._reference_written = False

    def write(self, molecule, alignment) -> dict:
        if not self._reference_written:
            surface = alignment.reference.surface
            surface.write_ply(self.reference_path, reference_mesh_colors(alignment.reference))
            self._reference_written = True
        probe_path = self._paths[(id(molecule), alignment.rank)]
        write_colored_meshes(alignment, probe_path)
        return {"probe_mesh_file": probe_path, "reference_mesh_file": self.reference_path}


def run(args) -> int:
    refuse_repeated_inputs(args.probes)
    if args.score_only and args.top != DEFAULT_TOP:
        raise UsageError("--score-only scores the one pose each probe has: --top does "
                         "not apply")
    _check_outputs(args)
    try:
        align_defaults()
    except RuntimeError as e:
        raise UsageError(str(e)) from None
    reporter = Reporter(quiet=args.quiet)
    options = engine_options(args)
    prep = preparation_options(args)
    record, more = _reference_record(args, reporter)
    molecules, errors = read_inputs(args.probes, reporter, **reading_options(args))
    if not molecules:
        raise no_readable_input(errors, "probe")
    meshes = _Meshes(args, record.name, molecules) if args.ply_dir else None
    reference, aligner, seconds_reference = _reference(args, record, prep, options)

    results, rows, views = [], [], _Views()
    sdf = points_csv = None
    n_poses = 0
    fewer = 0                       # probes with fewer distinct poses than --top
    apart = 0                       # --score-only: probes sharing nothing where they lie
    finished = 0                    # probes done, aligned or failed
    interrupted = 0                 # the exit status of a Ctrl-C or SIGTERM, if one came
    try:
        sdf = AtomicFile(args.out) if args.out else None
        points_csv = PointsCsv(args.points_csv) if args.points_csv else None
        work = _prepared_and_aligned(molecules, aligner, prep, args.threads, reporter,
                                     args.score_only)
        try:
            for i, molecule, probe, alignments, seconds in work:
                reporter.progress(i, len(molecules), molecule.name)
                try:
                    with record_messages(reporter, molecule):
                        if isinstance(probe, Exception):
                            raise probe
                        notes = []
                        blocks = [sdf_block(a, reference.name, notes) for a in alignments] \
                            if sdf else []
                        records = [a.to_dict() for a in alignments]
                except Exception as exc:        # noqa: BLE001 - each record fails on its own
                    reporter.failed(errors, molecule, exc, args.debug)
                    finished += 1
                    continue
                # a Ctrl-C is taken after the probe's files and records are all written:
                # the outputs of an interrupted run hold the same probes
                with signals_held():
                    finished += 1
                    try:
                        for a, rec in zip(alignments, records) if meshes else ():
                            rec.update(meshes.write(molecule, a))
                    except Exception as exc:    # noqa: BLE001 - as above
                        reporter.failed(errors, molecule, exc, args.debug)
                        continue
                    if notes:
                        reporter.note(f"{where_of(molecule)}: {notes[0]}")
                    if sdf:
                        sdf.write("".join(blocks))
                    if points_csv:
                        for a in alignments:
                            points_csv.add(a)
                    n_poses += len(alignments)
                    fewer += 0 < len(alignments) < args.top
                    apart += args.score_only and all(a.similarity == 0.0 for a in alignments)
                    views.add(alignments)
                    if not alignments:
                        reporter.note(f"{where_of(molecule)}: no alignment matched 3 or more "
                                      "surface points")
                    results.append({
                        "name": molecule.name, "source": molecule.source,
                        "index": molecule.index, "n_points": probe.n_points,
                        "alignments": records,
                        "seconds_prepare": round(seconds[0], 4),
                        "seconds_align": round(seconds[1], 4),
                        **({"notes": notes} if notes else {}),
                    })
                    rows.append((molecule, probe.n_points,
                                 alignments[0] if alignments else None, sum(seconds)))
        except KeyboardInterrupt as e:      # Ctrl-C, or SIGTERM (the CLI's Terminated)
            interrupted = interrupted_status(e)
        finally:
            work.close()                    # the probes queued are dropped, not aligned
        if interrupted and not finished:
            reporter.done()
            print("surfalign align: interrupted before any probe was aligned: nothing "
                  "written", file=sys.stderr)
            return interrupted
        reporter.done()
        if apart:
            reporter.note(f"{apart} of {counted(len(rows), 'probe')} share no surface or "
                          "volume with the reference where they lie (similarity 0): "
                          "--score-only scores the poses as given, in the reference's "
                          "frame (a probe elsewhere, an embedded SMILES, is not moved)")
        if fewer:
            reporter.note(f"{fewer} of {counted(len(rows), 'probe')} "
                          f"{'has' if fewer == 1 else 'have'} fewer than "
                          f"{args.top} distinct poses: a pose within --distinct-rmsd of a "
                          "better one, or matched far below the best, is not kept")
        written = _write_views(args, views, reporter)
        # an SDF or CSV without a pose would only claim a result: not written
        for flag, f in (("-o", sdf), ("--points-csv", points_csv)):
            if f and n_poses:
                f.commit()
                written[flag] = f.path
            elif f:
                reporter.note(f"no pose to write: {f.path} ({flag}) not written")
        if meshes and n_poses:
            written["--ply-dir"] = args.ply_dir
        if args.json:
            write_json(args.json, {
                "reference": {**_molecule_record(record, reference),
                              "only_first_record_used": more,
                              "seconds_prepare": round(seconds_reference, 4)},
                "results": results,
                "errors": [error_record(e) for e in errors],
                "parameters": {**prep, "top": args.top, "score_only": args.score_only,
                               "options": {**align_defaults(), **aligner.options}},
                "outputs": {"sdf": written.get("-o"),
                            "points_csv": written.get("--points-csv"),
                            "ply_dir": written.get("--ply-dir"),
                            "reference_mesh_file": meshes.reference_path
                            if meshes and n_poses else None,
                            "html": written.get("html"), "png": written.get("png")},
                "surfalign_version": __version__,
                # false: interrupted, the results are the probes done before it
                "complete": not interrupted,
            })
    except OSError as e:
        raise UsageError(cannot_write(e)) from None
    finally:
        for f in (sdf, points_csv):
            if f and not f.file.closed:
                f.discard()
    if args.json:
        written["json"] = args.json
    done = f"{finished} of {len(molecules)} probes" if interrupted else ""
    if args.json != "-" and not args.quiet:
        _print_summary(reference, rows, written, done,
                       by_tversky=bool(args.opt_rank_by_tversky))
    if interrupted:
        held = ", ".join(map(output_name, written.values()))
        print(f"surfalign align: interrupted after {done}; "
              + (f"the outputs hold those: {held}" if held else "no output holds a pose"),
              file=sys.stderr)
        return interrupted
    return EXIT_SOME_FAILED if errors else EXIT_OK


def _prepared_and_aligned(molecules, aligner, prep: dict, threads: int, reporter: Reporter,
                          score_only: bool = False):
    """(index, molecule, PreparedMolecule or its exception, alignments, (seconds of
    preparation, of alignment)) per probe, in order; score_only: its one pose where it
    lies (Aligner.score) instead of a search. Each probe is one task, prepared
    (RDKit's perception, then the engine on one core) and aligned by one of `threads`
    workers. The perception holds the GIL, the engine releases it, so one worker's
    perception runs while the others' engine work does. A window of prepare_batch
    tasks (4 per worker) is kept in flight, with no barrier between batches (a worker
    never waits for the slowest probe of a batch), and the results are yielded in input
    order, so the output is that of one thread and only the window's surfaces are held
    at once."""
    from concurrent.futures import ThreadPoolExecutor
    from .. import _engine
    n = _engine.thread_count(threads)
    window = prepare_batch(threads)
    # one probe only: its mesh may use every core; else one core per probe
    each = n if len(molecules) == 1 else 1

    def task(molecule):
        probe = prepare_many([molecule], threads=each, **prep)[0]
        if isinstance(probe, Exception):
            return probe, probe, 0.0
        t0 = time.perf_counter()
        try:
            poses = [aligner.score(probe)] if score_only else aligner.align(probe)
            return probe, poses, time.perf_counter() - t0
        except Exception as exc:            # noqa: BLE001 - reported with its record
            return probe, exc, time.perf_counter() - t0

    # RDKit's perception runs in the workers: what it says is collected (never printed
    # raw) and said once per window of records that were being prepared meanwhile
    pool = ThreadPoolExecutor(max_workers=n)
    try:
        with rdkit_messages() as log:
            notes = BatchNotes(reporter, log, window, len(molecules),
                               "records {first}-{last} of the probes")
            for k, molecule, (probe, alignments, seconds), submitted in in_order(
                    pool, task, molecules, window):
                notes.after(k, submitted)
                if isinstance(probe, Exception):
                    yield k, molecule, probe, [], (0.0, 0.0)
                    continue
                outcome = alignments if isinstance(alignments, Exception) else probe
                yield k, molecule, outcome, alignments, (sum(probe.seconds.values()),
                                                         seconds)
    finally:
        # stopped (Ctrl-C, or the caller closed the generator): the probes queued are
        # dropped and only those running finish, as a screen's chunk does
        pool.shutdown(wait=True, cancel_futures=True)


def _write_views(args, views: _Views, reporter: Reporter) -> dict:
    """The HTML page and the PNG picture of the kept poses; their paths."""
    written = {}
    if not (args.html or args.png):
        return written
    if not views.kept:
        reporter.note("no probe was aligned: no HTML page or picture written")
        return written
    if args.html:
        from ..html import write_alignment_html
        write_alignment_html(args.html, views.html_poses(), note=views.note())
        written["html"] = args.html
    if args.png:
        from ..pictures import write_alignment_png
        write_alignment_png(args.png, views.picture_poses())
        written["png"] = args.png
    return written


def _row_labels(molecules, width: int = 28) -> list:
    """Each probe's name in the table, cut to width; a name that more than one probe of
    the run has is followed by its file and record number (two files of one molecule, a
    series that numbers its compounds alike), so that each row says which it is."""
    from collections import Counter
    seen = Counter(m.name for m in molecules)
    out = []
    for m in molecules:
        if seen[m.name] < 2:
            out.append(m.name[:width])
            continue
        where = f" ({os.path.basename(str(m.source))}:{m.index + 1})"
        out.append(m.name[:max(1, width - len(where))] + where[:width - 1])
    return out


def _print_summary(reference, rows, written: dict, interrupted: str = "",
                   by_tversky: bool = False) -> None:
    """The table of the probes done; interrupted: how many, of a run stopped part way
    ("3 of 10 probes"), said in its first line; by_tversky: the poses ranked by tversky
    (--rank-by-tversky), as the legend under the table says."""
    if not rows:                    # every probe failed: its line on stderr says it all
        return
    stopped = f"; interrupted after {interrupted}" if interrupted else ""
    print(f"reference: {reference.name} ({reference.n_points} points){stopped}")
    print(f"{'probe':<28} {'points':>6} {'simil.':>7} {'tversky':>7} {'score':>7} "
          f"{'pt rmsd':>7} {'matched':>7} {'seconds':>8}")
    labels = _row_labels([m for m, *_ in rows])
    for name, (_, n_points, best, seconds) in zip(labels, rows):
        if best is None:
            print(f"{name[:28]:<28} {n_points:>6} {'-':>7} {'-':>7} {'-':>7} {'-':>7} {'-':>7} "
                  f"{seconds:>8.2f}")
        else:
            print(f"{name[:28]:<28} {n_points:>6} {best.similarity:>7.3f} {best.tversky:>7.3f} "
                  f"{best.score:>7.3f} {best.rmsd:>7.2f} {best.n_matched:>7} {seconds:>8.2f}")
    ranks = ("simil.: the final score; tversky: its probe-weighted form, which ranks "
             "(--rank-by-tversky)") if by_tversky else \
        "simil.: the final score, which ranks; tversky: its probe-weighted form"
    print(f"({ranks}; score: the paper's; pt rmsd: Å over the matched surface point pairs, "
          "not atoms)")
    files = [("aligned", written.get("-o")), ("page", written.get("html")),
             ("picture", written.get("png")), ("points", written.get("--points-csv")),
             ("meshes", written.get("--ply-dir")), ("record", written.get("json"))]
    print_files(files)
