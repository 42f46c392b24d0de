"""surfalign demo: the pipeline on the ligands bundled with the package.

For now (the surface stage): the SES of each bundled ligand as PLY, PNG and one JSON
document in the `surfalign surface` format. Later stages add their steps here.
"""

from __future__ import annotations

import argparse
import os
from importlib import resources

from ..files import OutputError, UniqueNames, prepare_output_dir, write_json
from ..pictures import write_surface_png
from ._common import EXIT_OK, EXIT_SOME_FAILED, Reporter, UsageError, read_inputs
from .surface import build_surfaces, document

EXAMPLES = "ligands.sdf"

DESCRIPTION = """\
Runs surfalign on two bundled ligands that share part of their structure (gefitinib,
an EGFR kinase inhibitor, and its anilinoquinazoline core cut from the same
conformer): the solvent-excluded surface of each, written as PLY mesh, PNG picture and
DIR/surface.json. Files of an earlier demo run in DIR are replaced.
"""


def add_parser(subparsers, common: argparse.ArgumentParser) -> None:
    p = subparsers.add_parser(
        "demo", parents=[common], help="run on the bundled example ligands",
        description=DESCRIPTION, epilog="example:\n  surfalign demo --out demo_out\n",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", required=True, metavar="DIR",
                   help="directory for the results (created if needed)")
    p.set_defaults(run=run)


def example_path(name: str = EXAMPLES) -> str:
    """Path of a bundled example file (installed inside the package)."""
    return str(resources.files("surfalign").joinpath("examples", name))


def run(args) -> int:
    try:
        prepare_output_dir(args.out)
    except OutputError as e:
        raise UsageError(str(e)) from None
    reporter = Reporter(quiet=args.quiet)
    molecules, errors = read_inputs([example_path()], reporter)
    probe_radius, vertex_density = 1.4, 20.0
    # the demo owns its directory: a second run replaces the files of the first
    meshes = UniqueNames(args.out, ".ply", overwrite=True)
    rows, records, pictures = [], [], []
    for molecule, surface, record in build_surfaces(
            molecules, reporter, errors, probe_radius=probe_radius,
            vertex_density=vertex_density, meshes=meshes, debug=args.debug):
        png = os.path.splitext(record["mesh_file"])[0] + ".png"
        write_surface_png(png, surface, molecule)
        records.append(record)
        pictures.append(png)
        rows.append((molecule.name, molecule.n_atoms, surface.area, surface.volume,
                     surface.n_vertices, surface.seconds))
    json_path = os.path.join(args.out, "surface.json")
    write_json(json_path, document(records, errors, probe_radius=probe_radius,
                                   vertex_density=vertex_density))
    print(f"{'molecule':<22} {'atoms':>5} {'area/Å²':>9} {'volume/Å³':>10} "
          f"{'vertices':>8} {'seconds':>8}")
    for name, atoms, area, volume, nv, seconds in rows:
        print(f"{name:<22} {atoms:>5} {area:>9.1f} {volume:>10.1f} {nv:>8} {seconds:>8.2f}")
    print(f"\nresults:  {json_path}")
    for record, png in zip(records, pictures):
        print(f"          {record['mesh_file']}  {png}")
    return EXIT_SOME_FAILED if errors else EXIT_OK
