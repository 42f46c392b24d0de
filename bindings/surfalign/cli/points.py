"""surfalign points: uniform points on each molecule's solvent-excluded surface."""

from __future__ import annotations

import argparse

from .. import __version__
from ..files import write_json
from ..points import hexagonal_density
from ._common import (EXIT_OK, EXIT_SOME_FAILED, Reporter, UsageError, add_input_options,
                      add_surface_hydrogens_option, add_surface_options, add_threads_option,
                      api_default, check_outputs,
                      check_preparation_options,
                      error_record, no_readable_input, planned_files, positive_float,
                      print_files, read_inputs, reading_options, whole_number)
from .surface import build_surfaces

DESCRIPTION = """\
Spreads N = area x density points uniformly over the solvent-excluded surface (SES) of
every molecule in the input files, as surfalign align places them: a farthest-point
sample of the SES mesh (or, with --init metis, as in Baum & Hege 2006, section 2.1:
METIS cuts the mesh into N patches and each patch's barycentre is projected onto it),
then Lloyd relaxation with geodesic Voronoi cells evens out the spacing, and the points
go onto the exact SES (of the heavy atoms only with --no-surface-hydrogens, as align
then builds it). The same molecule gives the same points in any pose. Reports
the points, their normals and nearest atoms and how even they are (the coefficient of
variation of nearest-neighbour distances) as JSON.
"""

EPILOG = """\
example:
  surfalign points ligands.sdf --spacing 2.0 --points-out points --png pictures \\
      --json points.json

--spacing D asks for points about D Å apart (hexagonal packing, density 2/(sqrt(3) D²);
the paper's Fig. 2 shows 2.0 and 1.0); --point-density gives the points per Å² instead.
On stdout a table per molecule (points, their mean nearest-neighbour distance and its
coefficient of variation) and the files written, unless --quiet or the JSON goes to
stdout (--json -).

Files are named after the molecules (points/aspirin.csv with columns
x,y,z,nx,ny,nz,cell_area,atom_index,atom_element, atom_index being the nearest atom's
0-based index in the record; pictures/aspirin.png: the initial
cells (with --init metis the METIS patches, as the paper's Fig. 2) and the relaxed
Voronoi cells with their points;
a second record of the same name in the run gets aspirin_2); the paths are in each
record. No existing file is replaced: a JSON, CSV or PNG file that exists stops the run
before any surface is built, unless --overwrite is given.

exit status: 0 all records done; 1 some failed (the others are still written, each
failure is in "errors" and on one stderr line); 2 usage error, an output that cannot be
written or exists, or no readable input (then nothing is written).
"""


def add_parser(subparsers, common: argparse.ArgumentParser) -> None:
    p = subparsers.add_parser(
        "points", parents=[common], help="uniform points on each molecule's surface",
        description=DESCRIPTION, epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter)
    add_input_options(p)
    how_many = p.add_mutually_exclusive_group()
    spacing = _default_spacing()
    how_many.add_argument("--spacing", type=positive_float, default=None, metavar="D",
                          help="approximate distance between neighbouring points in Å "
                               f"(default {spacing:g})")
    how_many.add_argument("--point-density", type=positive_float, default=None,
                          metavar="RHO", help="points per Å² (instead of --spacing; default: "
                          f"the density of --spacing {spacing:g}, "
                          f"{hexagonal_density(spacing):.2f} per Å²)")
    add_surface_options(p)
    add_surface_hydrogens_option(p)
    from .. import _engine
    defaults = _engine.prepare_defaults()
    p.add_argument("--init", choices=("farthest_point", "metis"), default=defaults["init"],
                   help=f"initial points (default {defaults['init']}; metis: the paper's "
                        "patches, slower)")
    p.add_argument("--max-iterations", type=whole_number(0),
                   default=defaults["relaxation_iterations"], metavar="N",
                   help=f"relaxation steps at most (default {defaults['relaxation_iterations']}; "
                        "0 keeps the initial points)")
    add_threads_option(p)
    p.add_argument("--points-out", metavar="DIR",
                   help="write one CSV of points per molecule into DIR (created if needed; "
                        "default: no CSV)")
    p.add_argument("--png", metavar="DIR",
                   help="write one PNG picture per molecule into DIR (created if needed; "
                        "default: no pictures)")
    p.add_argument("--json", metavar="FILE",
                   help="write the results as JSON to FILE ('-' for standard output; "
                        "default: none, the table on stdout only)")
    p.set_defaults(run=run)


def _default_spacing() -> float:
    from ..surface import Surface
    return api_default(Surface.points, "spacing")


def _xyz(rows) -> list:
    # full precision, as surfalign-engine writes them: the two give the same numbers
    return [[float(x), float(y), float(z)] for x, y, z in rows]


def points_record(molecule, surface, points, points_file, png_file) -> dict:
    """The JSON record of one molecule: the contract of issue 3 first, then extras."""
    return {
        "name": molecule.name,
        "source": molecule.source,
        "index": molecule.index,
        "area": surface.area,
        "n_points": points.n_points,
        "iterations": points.iterations,
        "converged": points.converged,
        "nn_distance_mean": points.nn_distance_mean,
        "nn_distance_cv": points.nn_distance_cv,
        "points": _xyz(points.positions),
        "normals": _xyz(points.normals),
        "atom_index": [int(i) for i in points.nearest_atom],
        "seconds": round(points.seconds, 4),
        "surface_seconds": round(surface.seconds, 4),
        "step_seconds": {k: round(v, 5) for k, v in points.step_seconds.items()},
        "nn_distance_mean_initial": points.nn_distance_mean_initial,
        "nn_distance_cv_initial": points.nn_distance_cv_initial,
        "last_step_rms": points.last_step_rms,
        "n_atoms": molecule.n_atoms,
        "n_triangles": surface.n_triangles,
        "points_file": points_file,
        "png_file": png_file,
        "hydrogens_added": molecule.hydrogens_added,
        "embedded": molecule.embedded,
    }


def run(args) -> int:
    # Outputs are checked before any work, so a long run never ends in "cannot write".
    check_outputs(args, files=[(args.json, None)], directories=[args.points_out, args.png],
                  inputs=args.inputs)
    if args.point_density is not None:
        how_many = {"point_density": args.point_density}
        density = args.point_density
    else:
        spacing = _default_spacing() if args.spacing is None else args.spacing
        how_many = {"spacing": spacing}
        density = hexagonal_density(spacing)
    # the preparation's point options, so these are the points `surfalign align` uses
    from .. import _engine
    defaults = _engine.prepare_defaults()
    options = {"max_iterations": args.max_iterations, "init": args.init,
               "tolerance": defaults["tolerance"],
               "over_relaxation": defaults["over_relaxation"], "seed": defaults["seed"]}
    check_preparation_options(probe_radius=args.probe_radius, vertex_density=args.vertex_density,
                              relaxation_iterations=args.max_iterations, init=args.init,
                              surface_hydrogens=args.surface_hydrogens, **how_many)
    reporter = Reporter(quiet=args.quiet)
    molecules, errors = read_inputs(args.inputs, reporter, **reading_options(args))
    if not molecules:
        raise no_readable_input(errors)
    names = [m.name for m in molecules]
    csvs = dict(zip(map(id, molecules),
                    planned_files(args.points_out, ".csv", names, args.overwrite,
                                  taken=[args.json])))
    pngs = dict(zip(map(id, molecules), planned_files(args.png, ".png", names, args.overwrite,
                                                      taken=[args.json])))
    records = []
    for molecule, surface, _ in build_surfaces(
            molecules, reporter, errors, probe_radius=args.probe_radius,
            vertex_density=args.vertex_density, debug=args.debug, threads=args.threads,
            points={**how_many, **options}, surface_hydrogens=args.surface_hydrogens):
        try:
            points = surface.points(**how_many, **options)
            csv_file, png_file = csvs[id(molecule)], pngs[id(molecule)]
            if csv_file:
                points.write_csv(csv_file, molecule.elements)
            if png_file:
                initial = surface.points(**how_many, **{**options, "max_iterations": 0})
                from ..pictures import write_points_png     # matplotlib only when drawing
                write_points_png(png_file, surface, points, initial, molecule)
        except Exception as exc:            # noqa: BLE001 - each record fails on its own
            reporter.failed(errors, molecule, exc, args.debug)
            continue
        records.append(points_record(molecule, surface, points, csv_file, png_file))
    document = {
        "molecules": records,
        "errors": [error_record(e) for e in errors],
        "parameters": {"probe_radius": args.probe_radius,
                       "vertex_density": args.vertex_density,
                       "spacing": how_many.get("spacing"), "point_density": density,
                       "max_iterations": args.max_iterations, "init": args.init,
                       "surface_hydrogens": args.surface_hydrogens},
        "surfalign_version": __version__,
    }
    try:
        if args.json is not None:
            write_json(args.json, document)
    except OSError as e:
        raise UsageError(f"cannot write {args.json}: {e.strerror or e}") from None
    if args.json != "-" and not args.quiet:
        _print_summary(records, args)
    return EXIT_SOME_FAILED if errors else EXIT_OK


def _print_summary(records: list, args) -> None:
    """A row per molecule placed (a failed record has its line on stderr) and the
    files."""
    if records:
        print(f"{'molecule':<28} {'points':>6} {'nn mean/Å':>9} {'nn cv':>6}")
    for r in records:
        print(f"{r['name'][:28]:<28} {r['n_points']:>6} {r['nn_distance_mean']:>9.2f} "
              f"{r['nn_distance_cv']:>6.3f}")
    csvs = args.points_out if any(r["points_file"] for r in records) else None
    pngs = args.png if any(r["png_file"] for r in records) else None
    print_files([("points", csvs), ("pictures", pngs), ("record", args.json)])
