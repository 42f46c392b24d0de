"""surfalign demo: the pipeline on the ligands bundled with the package.

The SES of each bundled ligand as PLY, PNG and one JSON document in the `surfalign
surface` format; then the core aligned onto the whole ligand, written as SDF, with its
distance from the place it was cut from (the right answer, stored in the file); then
the bundled SMILES library screened against gefitinib, as `surfalign screen` does it.
"""

from __future__ import annotations

import argparse
import os
import time
from importlib import resources

import numpy as np

from ..files import OutputError, refuse_existing, write_json, write_text
from ..align import align
from ..views import sdf_block
from ._common import (EXIT_OK, EXIT_SOME_FAILED, Reporter, UsageError, check_outputs,
                      errors_above, planned_files, read_inputs)
from .surface import build_surfaces, document

EXAMPLES = "ligands.sdf"

DESCRIPTION = """\
Runs surfalign on two bundled ligands that share part of their structure (gefitinib,
an EGFR kinase inhibitor, and its anilinoquinazoline core cut from the same
conformer): the solvent-excluded surface of each, written as PLY mesh, PNG picture and
DIR/surface.json; then the core, moved away by a known transform, aligned back onto
gefitinib by its surface points, with the heavy-atom RMSD to where it belongs: the pose
(DIR/aligned_core.sdf), an interactive page of the matched surface regions that opens
offline (DIR/alignment.html) and a picture of them (DIR/alignment.png); then a screen
of twelve drugs from SMILES against gefitinib, four of them EGFR inhibitors of its class
(4-anilinoquinazolines), ranked by the final score (DIR/screen_scores.csv and the best
poses, DIR/screen_hits.sdf). Files of an earlier run in DIR stop the run before any
work, unless --overwrite is given (`make demo` gives it: the demo's directory is its
own), which removes them first: a step that fails leaves none of its files behind, and
says why it did not run.
"""

ALIGNMENT_FILES = ("aligned_core.sdf", "alignment.html", "alignment.png")
SCREEN_LIBRARY = "screen_library.smi"
SCREEN_FILES = ("screen_scores.csv", "screen_hits.sdf")
# gefitinib's class, which the screen should rank first
ANILINOQUINAZOLINE = "c1ccc2ncnc(Nc3ccccc3)c2c1"


def add_parser(subparsers, common: argparse.ArgumentParser) -> None:
    p = subparsers.add_parser(
        "demo", parents=[common], help="run on the bundled example ligands",
        description=DESCRIPTION, epilog="example:\n  surfalign demo --out demo_out\n",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", required=True, metavar="DIR",
                   help="directory for the results (created if needed; required)")
    p.set_defaults(run=run)


def example_path(name: str = EXAMPLES) -> str:
    """Path of a bundled example file (installed inside the package)."""
    return str(resources.files("surfalign").joinpath("examples", name))


def run(args) -> int:
    check_outputs(args, directories=[args.out])
    reporter = Reporter(quiet=args.quiet)
    molecules, errors = read_inputs([example_path()], reporter)
    probe_radius, vertex_density = 1.4, 20.0
    # a file per bundled record, also of one that failed to read (its earlier run's
    # mesh is no result of this one), in the order of the records
    named = sorted([(m.index, m.name, m) for m in molecules] +
                   [(e.index, e.name, None) for e in errors
                    if e.index is not None and e.name], key=lambda r: r[0])
    meshes = planned_files(args.out, ".ply", [name for _, name, _ in named], True)
    mesh_files = [path for path, (_, _, m) in zip(meshes, named) if m is not None]
    json_path = os.path.join(args.out, "surface.json")
    files = [json_path, *meshes, *(os.path.splitext(m)[0] + ".png" for m in meshes),
             *(os.path.join(args.out, name) for name in ALIGNMENT_FILES + SCREEN_FILES)]
    try:
        refuse_existing(files, args.overwrite)
    except OutputError as e:
        raise UsageError(str(e)) from None
    # an earlier run's files (--overwrite) go before any work: a file the demo names
    # that is in DIR after it is this run's, and none stays looking current beside
    # the results of a step that failed this time
    for path in files:
        if os.path.lexists(path):
            os.remove(path)
    rows, records, pictures = [], [], []
    for molecule, surface, record in build_surfaces(
            molecules, reporter, errors, probe_radius=probe_radius,
            vertex_density=vertex_density, mesh_files=mesh_files, debug=args.debug):
        png = os.path.splitext(record["mesh_file"])[0] + ".png"
        from ..pictures import write_surface_png    # matplotlib only when drawing
        write_surface_png(png, surface, molecule)
        records.append(record)
        pictures.append(png)
        rows.append((molecule.name, molecule.n_atoms, surface.area, surface.volume,
                     surface.n_vertices, surface.seconds))
    write_json(json_path, document(records, errors, probe_radius=probe_radius,
                                   vertex_density=vertex_density))
    print(f"{'molecule':<22} {'atoms':>5} {'area/Å²':>9} {'volume/Å³':>10} "
          f"{'vertices':>8} {'seconds':>8}")
    for name, atoms, area, volume, nv, seconds in rows:
        print(f"{name:<22} {atoms:>5} {area:>9.1f} {volume:>10.1f} {nv:>8} {seconds:>8.2f}")
    # gefitinib is the bundled file's first record, the core its second: each step
    # runs only on the molecules it is about, and says so when one could not be read
    ligand = next((m for m in molecules if m.index == 0), None)
    core = next((m for m in molecules if m.index == 1), None)
    aligned = screened = None
    screen_errors = []
    unread = [what for what, m in (("gefitinib", ligand), ("the core", core)) if m is None]
    if unread:
        print(f"\nalignment: not run: {' and '.join(unread)} could not be read "
              f"{errors_above(len(errors))}")
    else:
        aligned = align_core(ligand, core, args.out)
    if ligand is None:
        print(f"screen: not run: its query, gefitinib, could not be read "
              f"{errors_above(len(errors))}")
    else:
        screened, screen_errors = screen_library(ligand, args.out, reporter)
    print(f"\nsurfaces: {json_path}")
    for record, png in zip(records, pictures):
        print(f"          {record['mesh_file']}  {png}")
    if aligned:
        sdf, page, picture = aligned
        print(f"pose:     {sdf}\npage:     {page}  (open in a web browser; works offline)"
              f"\npicture:  {picture}")
    if screened:
        print("screen:   " + "\n          ".join(screened))
    failed = errors or screen_errors or not aligned or not screened
    return EXIT_SOME_FAILED if failed else EXIT_OK


def screen_library(query, out_dir: str, reporter: Reporter):
    """Screens the bundled SMILES library against `query` (gefitinib), prints the ranking
    with which molecules are 4-anilinoquinazolines, writes SCORES.csv and HITS.sdf as
    `surfalign screen` does; returns (the paths written, the records that failed)."""
    from rdkit import Chem
    from ..screen import screen
    from .screen import write_hits, write_scores
    library = example_path(SCREEN_LIBRARY)
    result = screen(query, [library])
    for error in result.errors:
        reporter.error(error)
    pattern = Chem.MolFromSmarts(ANILINOQUINAZOLINE)
    ranked = result.top(len(result.hits))
    in_class = [h.rank for h in ranked if h.mol().HasSubstructMatch(pattern)]
    print(f"\nscreen of {os.path.basename(library)} against {result.query_name}: "
          f"{len(ranked)} molecules in {result.seconds:.1f} s")
    if ranked:
        print(f"{'rank':>5} {'name':<20} {'simil.':>7} {'tversky':>7}  4-anilinoquinazoline")
    for hit in ranked:
        mark = "yes" if hit.rank in in_class else ""
        print(f"{hit.rank:>5} {hit.name[:20]:<20} {hit.similarity:>7.3f} "
              f"{hit.tversky:>7.3f}  {mark}".rstrip())
    if in_class:
        print(f"4-anilinoquinazolines ({len(in_class)} of {len(ranked)}) at ranks "
              f"{', '.join(map(str, in_class))}")
    scores, hits = (os.path.join(out_dir, name) for name in SCREEN_FILES)
    write_scores(scores, result)
    if write_hits(hits, result, len(ranked)):
        return [scores, hits], result.errors
    return [scores], result.errors


def align_core(ligand, core, out_dir: str):
    """Aligns the bundled core onto gefitinib, prints the result and the heavy-atom RMSD
    to the place it was cut from; writes the pose (SDF), the page (HTML) and the picture
    (PNG) and returns their paths (None, and nothing written, when no pose is found)."""
    t0 = time.perf_counter()
    best = align(ligand, core, top=1)
    seconds = time.perf_counter() - t0
    print(f"\n{'alignment':<28} {'tversky':>7} {'score':>6} {'pt rmsd':>7} {'matched':>7} "
          f"{'atoms to true place/Å':>22} {'seconds':>8}")
    if not best:
        print(f"{core.name + ' -> ' + ligand.name:<28} no alignment found")
        return None
    a = best[0]
    truth = np.array(core.mol.GetProp("transform_to_gefitinib").split(), dtype=np.float64)
    heavy = np.array([atom.GetAtomicNum() > 1 for atom in core.mol.GetAtoms()])
    x = core.xyz[heavy]
    placed = x @ a.transform[:3, :3].T + a.transform[:3, 3]
    true_place = x @ truth[:9].reshape(3, 3).T + truth[9:]
    error = float(np.sqrt(((placed - true_place) ** 2).sum(axis=1).mean()))
    print(f"{core.name + ' -> ' + ligand.name:<28} {a.tversky:>7.3f} {a.score:>6.3f} "
          f"{a.rmsd:>7.2f} {a.n_matched:>7} {error:>22.2f} {seconds:>8.2f}")
    paths = [os.path.join(out_dir, name) for name in ALIGNMENT_FILES]
    write_text(paths[0], sdf_block(a, ligand.name))
    from ..html import write_alignment_html         # plotly and matplotlib only here
    from ..pictures import write_alignment_png
    write_alignment_html(paths[1], best)
    write_alignment_png(paths[2], best)
    return paths
