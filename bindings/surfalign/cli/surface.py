"""surfalign surface: the solvent-excluded surface of each molecule, as figures and PLY."""

from __future__ import annotations

import argparse

from .. import __version__, _engine
from ..align import prepare_batch
from ..files import write_json
from ..surface import ses_surface
from ._common import (EXIT_OK, EXIT_SOME_FAILED, Reporter, UsageError, add_input_options,
                      add_surface_hydrogens_option, add_surface_options,
                      add_threads_option, check_outputs,
                      check_preparation_options,
                      error_record, in_order, no_readable_input, planned_files,
                      print_files, read_inputs, reading_options)

DESCRIPTION = """\
Builds the exact solvent-excluded surface (SES) of every molecule in the input files as
a closed triangle mesh, and reports its area, volume and mesh quality as JSON. Radii are
Bondi's van der Waals radii (PQR and XYZR files give their own).
"""

EPILOG = """\
example:
  surfalign surface ligands.sdf aspirin.pqr --mesh-out meshes --json surface.json

On stdout a table per molecule (area, volume, mesh size, closed manifold) and the files
written, unless --quiet or the JSON goes to stdout (--json -).

Mesh files are named after the molecules (meshes/aspirin.ply; a second record of the
same name in the run gets aspirin_2.ply); the path written is in each record's
"mesh_file". No existing file is replaced: a JSON or mesh file that exists stops the run
before any surface is built, unless --overwrite is given.

exit status: 0 all records done; 1 some failed (the others are still written, each
failure is in "errors" and on one stderr line); 2 usage error, an output that cannot be
written or exists, or no readable input (then nothing is written).
"""


def add_parser(subparsers, common: argparse.ArgumentParser) -> None:
    p = subparsers.add_parser(
        "surface", parents=[common], help="solvent-excluded surface mesh of each molecule",
        description=DESCRIPTION, epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter)
    add_input_options(p)
    add_surface_options(p, stage="surface")
    add_surface_hydrogens_option(p)
    add_threads_option(p)
    p.add_argument("--mesh-out", metavar="DIR",
                   help="write one binary PLY mesh per molecule into DIR (created if "
                        "needed; default: no meshes)")
    p.add_argument("--json", metavar="FILE",
                   help="write the results as JSON to FILE ('-' for standard output; "
                        "default: none, the table on stdout only)")
    p.set_defaults(run=run)


def surface_record(molecule, surface, mesh_file) -> dict:
    """The JSON record of one molecule (the contract later tools rely on, plus extras)."""
    return {
        "name": molecule.name,
        "source": molecule.source,
        "index": molecule.index,
        "n_atoms": molecule.n_atoms,
        "area": surface.area,
        "volume": surface.volume,
        "n_vertices": surface.n_vertices,
        "n_triangles": surface.n_triangles,
        "closed_manifold": surface.closed_manifold,
        "components": surface.components,
        "cavities": surface.cavities,
        "seconds": round(surface.seconds, 4),
        "mesh_file": mesh_file,
        "cavity_volume": surface.cavity_volume,
        "max_abs_distance": surface.max_abs_distance,
        "min_angle_deg": surface.min_angle_stats(),
        "grid_spacing": surface.grid_spacing,
        "hydrogens_added": molecule.hydrogens_added,
        "embedded": molecule.embedded,
    }


def build_surfaces(molecules, reporter: Reporter, errors: list, *, probe_radius: float,
                   vertex_density: float, mesh_files=None, debug: bool = False,
                   threads: int = 0, points: dict = None, surface_hydrogens: bool = True):
    """Yields (molecule, surface, record) for each molecule whose surface was built (and
    written to its path in `mesh_files`, one per molecule, when given), in input order;
    failures are reported and appended to `errors`. The molecules are meshed `threads`
    at once (0: one per core; the engine releases the GIL, and the meshes do not depend
    on it), a window of prepare_batch in flight (in_order); with `points` (the options
    of Surface.points) their points are made there too. surface_hydrogens=False: the
    surfaces of the heavy atoms (ses_surface)."""
    from concurrent.futures import ThreadPoolExecutor
    n = _engine.thread_count(threads)
    one_each = {"threads": 1} if n > 1 else {}      # one molecule per core

    def work(molecule):
        try:
            surface = ses_surface(molecule, probe_radius=probe_radius,
                                  vertex_density=vertex_density,
                                  surface_hydrogens=surface_hydrogens, **one_each)
            if points is not None:
                surface.points(**points)            # kept with the surface
            return surface
        except Exception as exc:            # noqa: BLE001 - each record fails on its own
            return exc

    with ThreadPoolExecutor(max_workers=n) as pool:
        for k, molecule, surface, _ in in_order(pool, work, molecules,
                                                prepare_batch(threads)):
            reporter.progress(k, len(molecules), molecule.name)
            try:
                if isinstance(surface, Exception):
                    raise surface
                mesh_file = mesh_files[k] if mesh_files else None
                if mesh_file:
                    surface.write_ply(mesh_file)
            except Exception as exc:        # noqa: BLE001 - each record fails on its own
                reporter.failed(errors, molecule, exc, debug)
                continue
            yield molecule, surface, surface_record(molecule, surface, mesh_file)
    reporter.done()


def document(records, errors, *, probe_radius, vertex_density,
             surface_hydrogens: bool = True) -> dict:
    return {
        "molecules": records,
        "errors": [error_record(e) for e in errors],
        "parameters": {"probe_radius": probe_radius, "vertex_density": vertex_density,
                       "surface_hydrogens": surface_hydrogens},
        "surfalign_version": __version__,
    }


def run(args) -> int:
    # Outputs are checked before any work, so a long run never ends in "cannot write".
    check_outputs(args, files=[(args.json, None)], directories=[args.mesh_out],
                  inputs=args.inputs)
    check_preparation_options(probe_radius=args.probe_radius, vertex_density=args.vertex_density)
    reporter = Reporter(quiet=args.quiet)
    molecules, errors = read_inputs(args.inputs, reporter, **reading_options(args))
    if not molecules:
        raise no_readable_input(errors)
    mesh_files = planned_files(args.mesh_out, ".ply", [m.name for m in molecules],
                               args.overwrite, taken=[args.json])
    records = [record for _, _, record in build_surfaces(
        molecules, reporter, errors, probe_radius=args.probe_radius,
        vertex_density=args.vertex_density, mesh_files=mesh_files, debug=args.debug,
        threads=args.threads, surface_hydrogens=args.surface_hydrogens)]
    try:
        if args.json is not None:
            write_json(args.json, document(records, errors, probe_radius=args.probe_radius,
                                           vertex_density=args.vertex_density,
                                           surface_hydrogens=args.surface_hydrogens))
    except OSError as e:
        raise UsageError(f"cannot write {args.json}: {e.strerror or e}") from None
    if args.json != "-" and not args.quiet:
        _print_summary(records, args)
    return EXIT_SOME_FAILED if errors else EXIT_OK


def _print_summary(records: list, args) -> None:
    """A row per surface built (a failed record has its line on stderr) and the files."""
    if records:
        print(f"{'molecule':<28} {'area/Å²':>9} {'volume/Å³':>10} {'vertices':>8} "
              f"{'triangles':>9} {'closed':>6}")
    for r in records:
        print(f"{r['name'][:28]:<28} {r['area']:>9.1f} {r['volume']:>10.1f} "
              f"{r['n_vertices']:>8} {r['n_triangles']:>9} "
              f"{'yes' if r['closed_manifold'] else 'NO':>6}")
    meshes = args.mesh_out if any(r["mesh_file"] for r in records) else None
    print_files([("meshes", meshes), ("record", args.json)])
