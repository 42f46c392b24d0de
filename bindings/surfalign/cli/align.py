"""surfalign align: every molecule of PROBES placed onto the first molecule of REFERENCE."""

from __future__ import annotations

import argparse
import io
import time

from rdkit import Chem

from .. import __version__
from ..align import DEFAULT_TOP, Aligner, align_defaults, prepare, prepare_defaults, prepare_many
from ..chem import RecordError, read_molecules
from ..files import (AtomicFile, OutputError, UniqueNames, check_output_file,
                     prepare_output_dir, write_json)
from ..views import PointsCsv, write_colored_meshes
from ._common import (EXIT_OK, EXIT_SOME_FAILED, EXIT_USAGE, Reporter, UsageError,
                      add_reading_options, add_threads_option, error_record, one_line,
                      positive_float, positive_int, read_inputs, reading_options,
                      too_many_atoms)

DESCRIPTION = """\
Aligns every molecule of PROBES onto the first molecule of REFERENCE by matching
uniform points on their solvent-excluded surfaces (Baum & Hege 2006): surface points
with their chemistry (donor, acceptor, charge, aromatic, apolar), electrostatic and
lipophilicity potentials and shape index; starts from small common substructures of
the skeletons, greedy point matching with rigid refits, the best distinct poses kept.
Each pose is then fitted onto the reference's exact SES (point to plane, on the matched
region only) and the poses are ranked by the final score. From the shared surface area
  I = min(Σ a·(1 − (d/τ)²)₊·max(0, cos θ)·[chemistry compatible], A_ref)
over the probe's points (area a, distance d to the reference's SES, θ between the
normals, τ = --contact-tolerance):
  similarity = I / (A_probe + A_ref − I)          symmetric, in [0, 1]: rank a library
  tversky    = I / (β·A_probe + (1 − β)·A_ref)     probe-weighted (β = --tversky-probe-
                                                   weight): fragment searches
The paper's score k/min(|P|,|Q|)·exp(−α·rmsd) over the k matched point pairs stays in
the output as score.
"""

EPILOG = """\
example:
  surfalign align crystal_ligand.sdf library.sdf -o aligned.sdf --json align.json --top 3
  surfalign align crystal_ligand.sdf fragment.sdf --html view.html --png view.png

view.html is one page that opens offline (plotly embedded): the reference and the
placed probe as sticks, both surfaces with the matched regions in the same colours on
both, and a menu of the poses; view.png shows the same for a slide; --ply-dir writes
the coloured meshes for PyMOL, ChimeraX or MeshLab and --points-csv every point with its
chemistry and its match partner.

aligned.sdf holds each probe in the reference frame (K poses with --top K, best
first) with the SD properties surfalign_similarity, surfalign_tversky (the final
score), surfalign_score (the paper's), surfalign_rmsd (Å, over the matched point pairs),
surfalign_matched (matched pairs) and surfalign_rank. align.json lists per
probe the poses with their 4x4 transforms (applied to the probe's input coordinates)
and the matched (reference point, probe point) pairs. Matching options default to the
engine's values (shown below); the defaults were tuned on kinase, macrodomain, protease
and FEP+ ligand sets at 2 Å spacing.

exit status: 0 all probes aligned; 1 some probes failed (the others are still written,
each failure is in "errors" and on one stderr line); 2 usage error, an output that
cannot be written, an unusable reference, or no readable probe.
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
                   help="write the aligned probes as SDF with score properties")
    p.add_argument("--json", metavar="FILE",
                   help="write the results as JSON to FILE ('-' for standard output)")
    p.add_argument("--html", metavar="FILE",
                   help="an interactive page (opens offline): both molecules as sticks, both "
                        "surfaces with the matched regions coloured, a selector for the poses")
    p.add_argument("--png", metavar="FILE",
                   help="a picture of the matched regions on both surfaces and the placed "
                        "probe (the best poses of up to 6 probes)")
    p.add_argument("--ply-dir", metavar="DIR",
                   help="per pose the probe's mesh in the reference frame and the "
                        "reference's mesh, as PLY with the matched regions coloured")
    p.add_argument("--points-csv", metavar="FILE",
                   help="every surface point of every pose with its properties and its "
                        "match partner")
    prep = prepare_defaults()
    p.add_argument("--top", type=positive_int, default=DEFAULT_TOP, metavar="K",
                   help=f"distinct poses kept per probe (default {DEFAULT_TOP})")
    p.add_argument("--spacing", type=positive_float, default=prep["spacing"], metavar="D",
                   help=f"distance between surface points in Å (default {prep['spacing']:g})")
    p.add_argument("--probe", "--probe-radius", dest="probe_radius", type=positive_float,
                   default=prep["probe_radius"], metavar="R",
                   help=f"solvent probe radius in Å (default {prep['probe_radius']:g})")
    p.add_argument("--density", "--vertex-density", dest="vertex_density",
                   type=positive_float, default=prep["vertex_density"], metavar="V",
                   help=f"surface mesh vertices per Å² (default {prep['vertex_density']:g})")
    add_threads_option(p)
    add_reading_options(p)
    engine = p.add_argument_group(
        "matching options (defaults are the engine's)")
    defaults = _engine_defaults()
    helps = _engine_help() if defaults else {}
    for name, default in defaults.items():
        if name in _OWN:
            continue
        flag = "--" + name.replace("_", "-")
        helptext, unit = helps[name]
        if isinstance(default, bool):
            engine.add_argument(flag, dest=f"opt_{name}", default=None,
                                action=argparse.BooleanOptionalAction,
                                help=f"{helptext} (default {'on' if default else 'off'})")
        else:
            engine.add_argument(flag, dest=f"opt_{name}", default=None,
                                type=int if isinstance(default, int) else float,
                                metavar=name.split("_")[-1][0].upper(),
                                help=f"{helptext} (default {default:g}"
                                     f"{' ' + unit if unit else ''})")
    p.set_defaults(run=run)




def engine_options(args) -> dict:
    """The matching options given on the command line (the rest stay the engine's)."""
    return {k[4:]: v for k, v in vars(args).items() if k.startswith("opt_") and v is not None}


def _first_record(path: str, args):
    for record in read_molecules(path, add_hs=args.add_hs, embed=args.embed):
        return record
    return RecordError(path, None, None, "no molecule in the file")


def _sdf_block(alignment, reference_name: str) -> str:
    mol = alignment.aligned_mol()
    mol.SetProp("surfalign_similarity", f"{alignment.similarity:.6f}")
    mol.SetProp("surfalign_tversky", f"{alignment.tversky:.6f}")
    mol.SetProp("surfalign_score", f"{alignment.score:.6f}")
    mol.SetProp("surfalign_rmsd", f"{alignment.rmsd:.4f}")
    mol.SetProp("surfalign_matched", str(alignment.n_matched))
    mol.SetProp("surfalign_rank", str(alignment.rank))
    mol.SetProp("surfalign_reference", reference_name)
    for kekulize in (True, False):      # unsanitised records may not kekulize
        text = io.StringIO()
        writer = Chem.SDWriter(text)
        writer.SetKekulize(kekulize)
        try:
            writer.write(mol)
            writer.close()
            return text.getvalue()
        except (RuntimeError, ValueError, Chem.KekulizeException):
            continue
    raise RuntimeError("RDKit cannot write the aligned molecule as SDF")


def _molecule_record(molecule, prepared) -> dict:
    return {"name": molecule.name, "source": molecule.source, "index": molecule.index,
            "n_atoms": molecule.n_atoms, "n_points": prepared.n_points,
            "area": prepared.area}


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
    """Every output can be written, or a UsageError before any work."""
    try:
        inputs = [args.reference, *args.probes]
        for path in (args.json, args.out, args.html, args.png, args.points_csv):
            if path:
                check_output_file(path, inputs)
        if args.ply_dir:
            prepare_output_dir(args.ply_dir)
    except OutputError as e:
        raise UsageError(str(e)) from None
    for flag, path in (("--html", args.html), ("--png", args.png),
                       ("--points-csv", args.points_csv)):
        if path == "-":
            raise UsageError(f"{flag} needs a file name, not '-'")


def _reference(args, prep: dict, options: dict):
    record = too_many_atoms(_first_record(args.reference, args), args.max_atoms)
    if isinstance(record, RecordError):
        raise UsageError(f"reference {record}")
    t0 = time.perf_counter()
    try:
        reference = prepare(record, **prep)
        aligner = Aligner(reference, top=args.top, **options)
    except (ValueError, RuntimeError) as e:
        raise UsageError(f"reference {record.source} record {record.index + 1} "
                         f"({record.name}): {one_line(e)}") from None
    return record, reference, aligner, time.perf_counter() - t0


def _write_meshes(names: UniqueNames, alignment) -> dict:
    stem = f"{alignment.probe.name}_pose{alignment.rank}"
    probe_path = names.path(stem)
    reference_path = names.path(stem + "_reference")
    write_colored_meshes(alignment, reference_path, probe_path)
    return {"probe_mesh_file": probe_path, "reference_mesh_file": reference_path}


def run(args) -> int:
    _check_outputs(args)
    try:
        align_defaults()
    except RuntimeError as e:
        raise UsageError(str(e)) from None
    reporter = Reporter(quiet=args.quiet)
    options = engine_options(args)
    prep = {"spacing": args.spacing, "probe_radius": args.probe_radius,
            "vertex_density": args.vertex_density}
    record, reference, aligner, seconds_reference = _reference(args, prep, options)

    molecules, errors = read_inputs(args.probes, reporter, **reading_options(args))
    results, rows, views = [], [], _Views()
    sdf = AtomicFile(args.out) if args.out else None
    points_csv = PointsCsv(args.points_csv) if args.points_csv else None
    meshes = UniqueNames(args.ply_dir, ".ply") if args.ply_dir else None
    try:
        for i, molecule, probe, alignments, seconds in _prepared_and_aligned(
                molecules, aligner, prep, args.threads):
            reporter.progress(i, len(molecules), molecule.name)
            try:
                if isinstance(probe, Exception):
                    raise probe
                blocks = [_sdf_block(a, reference.name) for a in alignments] if sdf else []
                records = [a.to_dict() for a in alignments]
                if meshes:
                    for a, rec in zip(alignments, records):
                        rec.update(_write_meshes(meshes, a))
            except Exception as exc:        # noqa: BLE001 - each record fails on its own
                reporter.failed(errors, molecule, exc, args.debug)
                continue
            if sdf:
                sdf.write("".join(blocks))
            if points_csv:
                for a in alignments:
                    points_csv.add(a)
            views.add(alignments)
            if not alignments:
                reporter.note(f"{molecule.source} record {molecule.index + 1} "
                              f"({molecule.name}): no alignment matched 3 or more surface "
                              "points")
            results.append({
                "name": molecule.name, "source": molecule.source, "index": molecule.index,
                "n_points": probe.n_points, "alignments": records,
                "seconds_prepare": round(seconds[0], 4), "seconds_align": round(seconds[1], 4),
            })
            rows.append((molecule.name, probe.n_points, alignments[0] if alignments else None,
                         sum(seconds)))
        reporter.done()
        written = _write_views(args, views, reporter)
        for f in (sdf, points_csv):
            if f:
                f.commit()
        if args.json:
            write_json(args.json, {
                "reference": {**_molecule_record(record, reference),
                              "seconds_prepare": round(seconds_reference, 4)},
                "results": results,
                "errors": [error_record(e) for e in errors],
                "parameters": {"spacing": args.spacing, "probe_radius": args.probe_radius,
                               "vertex_density": args.vertex_density, "top": args.top,
                               "options": {**align_defaults(), **aligner.options}},
                "outputs": {"sdf": args.out, "points_csv": args.points_csv,
                            "ply_dir": args.ply_dir, **written},
                "surfalign_version": __version__,
            })
    except OSError as e:
        raise UsageError(f"cannot write: {e.strerror or e}"
                         + (f" ({e.filename})" if e.filename else "")) from None
    finally:
        for f in (sdf, points_csv):
            if f and not f.file.closed:
                f.discard()
    if args.json != "-" and not args.quiet:
        _print_summary(reference, rows, args, written)
    if not molecules:
        return EXIT_USAGE
    return EXIT_SOME_FAILED if errors else EXIT_OK


def _prepared_and_aligned(molecules, aligner, prep: dict, threads: int):
    """(index, molecule, PreparedMolecule or its exception, alignments, (seconds of
    preparation, of alignment)) per probe, in order. The probes are prepared and aligned
    a batch at a time, `threads` at once (the engine releases the GIL), so the output is
    that of one thread and only a batch's surfaces are held at a time."""
    from concurrent.futures import ThreadPoolExecutor
    from .. import _engine
    n = _engine.thread_count(threads)
    batch = 4 * n

    def timed_align(probe):
        if isinstance(probe, Exception):
            return probe, 0.0
        t0 = time.perf_counter()
        try:
            return aligner.align(probe), time.perf_counter() - t0
        except Exception as exc:            # noqa: BLE001 - reported with its record
            return exc, time.perf_counter() - t0

    with ThreadPoolExecutor(max_workers=n) as pool:
        for start in range(0, len(molecules), batch):
            chunk = molecules[start:start + batch]
            prepared = prepare_many(chunk, threads=n, **prep)
            aligned = list(pool.map(timed_align, prepared))
            for k, (molecule, probe, (alignments, seconds)) in enumerate(
                    zip(chunk, prepared, aligned)):
                if isinstance(probe, Exception):
                    yield start + k, molecule, probe, [], (0.0, 0.0)
                    continue
                outcome = alignments if isinstance(alignments, Exception) else probe
                yield (start + k, molecule, outcome, alignments,
                       (sum(probe.seconds.values()), seconds))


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


def _print_summary(reference, rows, args, written: dict) -> None:
    print(f"reference: {reference.name} ({reference.n_points} points)")
    print(f"{'probe':<28} {'points':>6} {'simil.':>7} {'tversky':>7} {'score':>7} "
          f"{'rmsd/Å':>7} {'matched':>7} {'seconds':>8}")
    for name, n_points, best, seconds in rows:
        if best is None:
            print(f"{name[:28]:<28} {n_points:>6} {'-':>7} {'-':>7} {'-':>7} {'-':>7} {'-':>7} "
                  f"{seconds:>8.2f}")
        else:
            print(f"{name[:28]:<28} {n_points:>6} {best.similarity:>7.3f} {best.tversky:>7.3f} "
                  f"{best.score:>7.3f} {best.rmsd:>7.2f} {best.n_matched:>7} {seconds:>8.2f}")
    files = [("aligned", args.out), ("page", written.get("html")),
             ("picture", written.get("png")), ("points", args.points_csv),
             ("meshes", args.ply_dir)]
    files = [(label, path) for label, path in files if path]
    if files:
        print()
        for label, path in files:
            print(f"{label + ':':<9} {path}")
