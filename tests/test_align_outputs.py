"""What `surfalign align` leaves behind, opened the way a user would open it: the SDF in
RDKit with its SD properties, the PLY meshes with their colours, the points CSV, the
HTML page (library embedded, data inside; in headless Chromium when it is installed)
and the PNG; and every kind of bad input ending in one line on stderr with the good
records of the same run written."""

import csv
import json
import os
import shutil
import subprocess

import numpy as np
import pytest
from PIL import Image
from rdkit import Chem

from surfalign import _engine

from conftest import (BAD_INPUTS, DATA, assert_one_line, protein_sized_xyzr, read_ply,
                      run_surfalign, strict_json)

pytestmark = pytest.mark.skipif(not hasattr(_engine, "align_surfaces"),
                                reason="this build of the engine has no alignment stage")

ALIGN = DATA / "align"
REFERENCE = ALIGN / "reference_hydroxybenzyl_acetamide.sdf"
GOOD = ALIGN / "regression_benzenes.sdf"          # four small benzenes, all align
GREY = (204, 204, 204)                            # views.UNMATCHED as bytes


def stderr_lines(proc):
    return [line for line in proc.stderr.splitlines() if line.strip()]


def sdf_names(path):
    return [m.GetProp("_Name") for m in Chem.SDMolSupplier(str(path), removeHs=False)]


@pytest.fixture(scope="module")
def full_run(tmp_path_factory):
    """One run with every output, two poses per probe."""
    d = tmp_path_factory.mktemp("outputs")
    files = {"sdf": d / "aligned.sdf", "json": d / "align.json", "html": d / "view.html",
             "png": d / "view.png", "ply": d / "meshes", "csv": d / "points.csv"}
    proc = run_surfalign("align", REFERENCE, GOOD, "--top", "2", "-o", files["sdf"],
                         "--json", files["json"], "--html", files["html"], "--png",
                         files["png"], "--ply-dir", files["ply"], "--points-csv",
                         files["csv"])
    assert proc.returncode == 0, proc.stderr
    doc = strict_json(files["json"].read_text())
    return proc, files, doc


def poses(doc):
    return [(res, a) for res in doc["results"] for a in res["alignments"]]


def test_summary_names_every_output(full_run):
    proc, files, _ = full_run
    for key in ("sdf", "html", "png", "csv", "ply"):
        assert str(files[key]) in proc.stdout, (key, proc.stdout)
    assert "score" in proc.stdout and "matched" in proc.stdout


def test_sdf_reads_back_with_the_sd_properties(full_run):
    _, files, doc = full_run
    mols = list(Chem.SDMolSupplier(str(files["sdf"]), removeHs=False))
    assert len(mols) == len(poses(doc)) and all(m is not None for m in mols)
    for mol, (res, a) in zip(mols, poses(doc)):
        assert mol.GetProp("_Name") == res["name"]
        assert int(mol.GetProp("surfalign_rank")) == a["rank"]
        assert int(mol.GetProp("surfalign_matched")) == a["n_matched"]
        assert float(mol.GetProp("surfalign_score")) == pytest.approx(a["score"], abs=1e-5)
        assert float(mol.GetProp("surfalign_rmsd")) == pytest.approx(a["rmsd"], abs=1e-3)
        assert mol.GetNumConformers() == 1 and mol.GetConformer().Is3D()


def test_ply_meshes_read_back_with_colours_marking_the_matched_regions(full_run):
    _, files, doc = full_run
    assert doc["outputs"]["ply_dir"] == str(files["ply"])
    for res, a in poses(doc):
        header, v, faces = read_ply(a["probe_mesh_file"])
        assert {"red", "green", "blue", "nx"} <= set(v), header
        rgb = np.column_stack([v["red"], v["green"], v["blue"]]).astype(int)
        grey = np.all(rgb == GREY, axis=1)
        # matched regions are coloured, the rest grey: both occur
        assert 0.05 < 1.0 - grey.mean() < 1.0, grey.mean()
        assert faces.max() == len(rgb) - 1
        assert os.path.basename(a["probe_mesh_file"]) == f"{res['name']}_pose{a['rank']}.ply"


def test_ply_dir_writes_the_reference_mesh_once(full_run):
    _, files, doc = full_run
    (reference,) = {a["reference_mesh_file"] for _, a in poses(doc)}
    assert doc["outputs"]["reference_mesh_file"] == reference
    assert sorted(os.listdir(files["ply"])) == sorted(
        [os.path.basename(reference)] + [os.path.basename(a["probe_mesh_file"])
                                         for _, a in poses(doc)])
    _, v, _ = read_ply(reference)
    rgb = np.column_stack([v["red"], v["green"], v["blue"]]).astype(int)
    # the key to the probes' colours: every region in the colour its matches get
    assert not np.all(rgb == GREY, axis=1).any()
    assert len(np.unique(rgb, axis=0)) >= 10


def test_probe_mesh_is_placed_in_the_reference_frame(full_run):
    _, files, doc = full_run
    res, a = poses(doc)[0]
    _, placed, _ = read_ply(a["probe_mesh_file"])
    _, ref, _ = read_ply(a["reference_mesh_file"])
    xyz = np.column_stack([placed["x"], placed["y"], placed["z"]])
    ref_xyz = np.column_stack([ref["x"], ref["y"], ref["z"]])
    # a benzene placed on the reference's ring: centroids a few Å apart, not the 3+ Å of
    # the probe's own input frame
    assert np.linalg.norm(xyz.mean(0) - ref_xyz.mean(0)) < 3.0


def test_points_csv_has_every_point_with_properties_and_symmetric_partners(full_run):
    _, files, doc = full_run
    with open(files["csv"], newline="") as f:
        rows = list(csv.DictReader(f))
    from surfalign.views import POINT_COLUMNS
    assert list(rows[0]) == POINT_COLUMNS
    n_ref = doc["reference"]["n_points"]
    d_max = doc["parameters"]["options"]["d_max"]
    for res, a in poses(doc):
        mine = [r for r in rows if r["probe"] == res["name"] and int(r["rank"]) == a["rank"]]
        ref = {int(r["point"]): r for r in mine if r["molecule"] == "reference"}
        probe = {int(r["point"]): r for r in mine if r["molecule"] == "probe"}
        assert len(ref) == n_ref and len(probe) == res["n_points"]
        pairs = {(int(r["point"]), int(r["partner"])) for r in ref.values() if r["partner"]}
        assert pairs == {tuple(p) for p in a["matched"]}
        for i, j in pairs:
            assert int(probe[j]["partner"]) == i
            assert float(ref[i]["pair_distance"]) <= d_max + 1e-3
        for r in mine:
            assert r["class"] and -1.0 <= float(r["shape_index"]) <= 1.0
            assert abs(np.linalg.norm([float(r[k]) for k in ("nx", "ny", "nz")]) - 1) < 1e-3


def test_html_page_embeds_plotly_and_the_data(full_run):
    _, files, doc = full_run
    text = files["html"].read_text(encoding="utf-8")
    assert doc["outputs"]["html"] == str(files["html"])
    assert len(text) > 3_000_000                   # plotly.js itself, a few MB
    assert "<script src=" not in text.replace("<script src=\"data:", "")   # nothing fetched
    assert "Plotly.newPlot" in text and 'id="surfalign-view"' in text
    for res, a in poses(doc):
        assert res["name"] in text
        assert f"{a['score']:.3f}" in text
    assert "reference surface" in text and "probe surface" in text


CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser") \
    or shutil.which("google-chrome")

_BROWSER_CHECK = """<script>
setTimeout(function () {
  var gd = document.getElementById('surfalign-view');
  var cam = {eye: {x: 3.25, y: 0.5, z: 0.5}, up: {x: 0, y: 0, z: 1},
             center: {x: 0, y: 0, z: 0}};
  Plotly.relayout(gd, {'scene.camera': cam}).then(function () {
    setTimeout(function () {
      document.body.setAttribute('data-sync', gd.layout.scene2.camera.eye.x);
      document.body.setAttribute('data-sync3', gd.layout.scene3.camera.eye.x);
      // the page's menu, as a user picks its second entry
      var menu = document.getElementById('surfalign-pose');
      menu.value = '1';
      menu.dispatchEvent(new Event('change'));
      setTimeout(function () {
        var shown = gd.data.filter(function (t) { return t.visible === true; });
        document.body.setAttribute('data-shown', JSON.stringify(
          shown.map(function (t) { return t.name; })));
        document.body.setAttribute('data-title',
          document.getElementById('surfalign-pose-title').textContent);
        var meta = gd.layout.meta, colours = gd.data[0].vertexcolor;
        var first = meta.reference_vertex_point.every(function (p, v) {
          return colours[v] === meta.pose_colors[0][p]; });
        var second = meta.reference_vertex_point.every(function (p, v) {
          return colours[v] === meta.pose_colors[1][p]; });
        document.body.setAttribute('data-recoloured', String(second && !first));
        var see = document.getElementById('surfalign-see-through');
        see.checked = true;
        see.dispatchEvent(new Event('change'));
        setTimeout(function () {
          document.body.setAttribute('data-opacity', JSON.stringify(gd.data.filter(
            function (t) { return t.type === 'mesh3d'; }).map(function (t) {
              return t.opacity; })));
        }, 300);
      }, 500);
    }, 500);
  });
}, 1500);
</script></body>"""


@pytest.mark.skipif(CHROMIUM is None, reason="needs a headless Chromium to run the page")
def test_html_page_runs_offline_views_turn_together_and_the_menu_selects(full_run,
                                                                         tmp_path):
    _, files, doc = full_run
    page = tmp_path / "checked.html"
    page.write_text(files["html"].read_text(encoding="utf-8").replace("</body>",
                                                                      _BROWSER_CHECK))
    proc = subprocess.run(
        [CHROMIUM, "--headless=new", "--no-sandbox", "--disable-gpu", "--use-gl=swiftshader",
         "--enable-unsafe-swiftshader", "--virtual-time-budget=20000", "--dump-dom",
         page.as_uri()], capture_output=True, text=True, timeout=180)
    body = proc.stdout[proc.stdout.find("<body"):]
    body = body[:body.find(">")]
    assert 'data-sync="3.25"' in body and 'data-sync3="3.25"' in body, proc.stderr[-2000:]
    assert 'data-recoloured="true"' in body            # the one reference mesh, re-coloured
    opacity = json.loads(body.split('data-opacity="')[1].split('"')[0].replace("&quot;", '"'))
    assert len(opacity) == 1 + len(poses(doc)) and set(opacity) == {0.45}
    # the page shows the probes best first by their final score (comparable across
    # probes), each probe's poses in rank order
    ranked = sorted(doc["results"], key=lambda res: -res["alignments"][0]["similarity"])
    second_res, second = [(res, a) for res in ranked for a in res["alignments"]][1]
    title = body.split('data-title="')[1].split('"')[0]
    assert title.startswith(f"{second_res['name']} on ") and f"pose {second['rank']}" in title
    shown = json.loads(body.split("data-shown=\"")[1].split("\"")[0].replace("&quot;", '"'))
    assert shown.count("reference surface") == 1 and shown.count("probe surface") == 1
    assert {n for n in shown if n.startswith("probe:")} == {f"probe: {second_res['name']}"}


def _screenshot(page, png):
    subprocess.run(
        [CHROMIUM, "--headless=new", "--no-sandbox", "--disable-gpu", "--use-gl=swiftshader",
         "--enable-unsafe-swiftshader", "--hide-scrollbars", "--window-size=1500,1000",
         "--virtual-time-budget=20000", f"--screenshot={png}", page.as_uri()],
        capture_output=True, text=True, timeout=180)
    with Image.open(png) as image:
        return np.asarray(image.convert("RGB"), dtype=np.int64)


@pytest.mark.skipif(CHROMIUM is None, reason="needs a headless Chromium to run the page")
def test_html_page_screenshot_shows_opaque_matched_regions_and_visible_sticks(full_run,
                                                                            tmp_path):
    """What a user sees, not what the DOM holds: the rendered page has the surfaces'
    matched regions in several rainbow colours in the first two views, and the probe's
    cyan carbons drawn in the third."""
    _, files, _ = full_run
    pixels = _screenshot(files["html"], tmp_path / "page.png")
    assert pixels.shape[:2] == (1000, 1500)
    band = pixels[150:700]                          # the three views, below the text
    assert band.std() > 20                          # not a blank canvas
    views = np.array_split(band, 3, axis=1)
    for view in views[:2]:
        saturated = (view.max(axis=2) - view.min(axis=2)) > 60
        assert saturated.mean() > 0.03, saturated.mean()
        hues = {tuple(c) for c in (view[saturated] // 64).tolist()}
        assert len(hues) >= 4, hues                 # a rainbow, not one colour
    right = views[2]
    cyan = (right[..., 2] > 150) & (right[..., 1] > 130) & (right[..., 0] < 80)
    assert cyan.mean() > 0.001, cyan.mean()         # the probe's sticks
    assert not cyan[:, :10].any()


def test_html_page_stores_the_reference_mesh_once(full_run):
    _, files, doc = full_run
    text = files["html"].read_text(encoding="utf-8")
    assert text.count('"name":"reference surface"') == 1
    assert text.count('"name":"probe surface"') == len(poses(doc))


def test_png_is_a_picture_of_sensible_size(full_run):
    _, files, doc = full_run
    assert doc["outputs"]["png"] == str(files["png"])
    with Image.open(files["png"]) as image:
        image.verify()
    with Image.open(files["png"]) as image:
        assert image.format == "PNG" and image.width == 1800
        n_probes = len(doc["results"])              # best pose of each, one row each
        assert 400 * n_probes < image.height < 900 * n_probes
        pixels = np.asarray(image.convert("RGB"), dtype=np.float64)
    assert pixels.std() > 20                         # not a blank page
    coloured = (pixels.max(axis=2) - pixels.min(axis=2)) > 60
    assert coloured.mean() > 0.01                    # matched regions and sticks show


def test_png_has_a_colour_key_probe_carbons_unlike_any_halogen_little_empty_space(full_run):
    from surfalign.style import ELEMENT_COLORS, PROBE_CARBON
    for halogen in ("F", "Cl", "Br", "I"):
        assert np.abs(np.subtract(PROBE_CARBON, ELEMENT_COLORS[halogen])).max() > 0.3
    _, files, _ = full_run
    with Image.open(files["png"]) as image:
        pixels = np.asarray(image.convert("RGB"), dtype=np.int64)
    key = pixels[-int(0.06 * len(pixels)):]          # the key along the bottom
    saturated = (key.max(axis=2) - key.min(axis=2)) > 60
    assert len({tuple(c) for c in (key[saturated] // 64).tolist()}) >= 8   # the rainbow
    probe_carbon = np.round(np.array(PROBE_CARBON) * 255)
    assert (np.abs(key - probe_carbon).max(axis=2) < 12).any()   # its swatch in the key
    # no band of white across the picture taller than 8 % of it
    white = (pixels.min(axis=2) > 245).all(axis=1)
    longest = run = 0
    for row in white:
        run = run + 1 if row else 0
        longest = max(longest, run)
    assert longest < 0.08 * len(pixels), longest


def test_one_probe_picture_shows_its_poses(tmp_path):
    png = tmp_path / "one.png"
    proc = run_surfalign("align", REFERENCE, REFERENCE, "--top", "2", "--png", png)
    assert proc.returncode == 0, proc.stderr
    with Image.open(png) as image:
        assert image.width == 1800 and image.height > 400


def test_page_or_picture_of_one_alignment_was_not_subscriptable(tmp_path):
    """write_alignment_html(path, align(...)[0]) stopped on "'Alignment' object is not
    subscriptable", and a generator of poses was taken twice by the page; one pose is a
    page of one, a generator is read once."""
    import surfalign
    import surfalign.pictures
    from rdkit.Chem import AllChem
    mol = Chem.AddHs(Chem.MolFromSmiles("Oc1ccccc1"))
    AllChem.EmbedMolecule(mol, randomSeed=3)
    poses = surfalign.align(mol, mol, top=2)
    surfalign.html.write_alignment_html(tmp_path / "one.html", poses[0])
    surfalign.html.write_alignment_html(tmp_path / "gen.html", (a for a in poses))
    assert "<td>1</td>" in (tmp_path / "one.html").read_text()
    assert (tmp_path / "gen.html").read_text().count("<tr><td>") == len(poses)
    surfalign.pictures.write_alignment_png(tmp_path / "one.png", poses[0])
    with Image.open(tmp_path / "one.png") as image:
        assert image.width == 1800


def test_png_probe_on_its_reference_hidden_under_it():
    """A probe placed exactly on the reference (the demo's core, 0.00 Å) was drawn
    under the reference's sticks, so most of it could not be seen: the probe is now its
    own layer below the reference's thin rimless lines."""
    import surfalign
    from matplotlib.collections import LineCollection
    from rdkit.Chem import AllChem
    from surfalign.pictures import alignment_figure
    from surfalign.style import PROBE_CARBON, REFERENCE_CARBON
    mol = Chem.AddHs(Chem.MolFromSmiles("Oc1ccc(CC(N)=O)cc1"))
    AllChem.EmbedMolecule(mol, randomSeed=3)
    poses = surfalign.align(mol, mol, top=1)
    sticks_panel = alignment_figure(poses, width=600).axes[2]
    layers = sorted((c for c in sticks_panel.collections if isinstance(c, LineCollection)),
                    key=lambda c: c.get_zorder())

    def has(layer, colour):
        return bool(np.any(np.all(np.isclose(layer.get_colors()[:, :3], colour), axis=1)))
    assert len(layers) == 2
    assert has(layers[0], PROBE_CARBON) and not has(layers[0], REFERENCE_CARBON)
    assert has(layers[1], REFERENCE_CARBON) and not has(layers[1], PROBE_CARBON)
    assert not has(layers[1], (0.15, 0.15, 0.15))       # no dark rim over the probe
    assert max(layers[1].get_linewidths()) < min(layers[0].get_linewidths())


def test_png_matched_points_were_counted_of_the_smaller_molecule():
    """The row title said "47 of 112 points matched" with 112 the reference's points
    and 126 the probe's; it now says both counts, and a pose scored where it lies
    (surfalign.score, --score-only) is "as given", not "pose 1" of "best poses"."""
    import surfalign
    from rdkit.Chem import AllChem
    from surfalign.pictures import alignment_figure
    ref = Chem.AddHs(Chem.MolFromSmiles("c1ccc2ccccc2c1"))
    probe = Chem.AddHs(Chem.MolFromSmiles("Cc1ccccc1"))
    AllChem.EmbedMolecule(ref, randomSeed=1)
    AllChem.EmbedMolecule(probe, randomSeed=2)
    pose = surfalign.align(ref, probe)[0]
    texts = [t.get_text() for t in alignment_figure([pose], width=600).texts]
    row = next(t for t in texts if "point pairs matched" in t)
    assert f"{pose.n_matched} point pairs matched (of {pose.probe.n_points} probe and " \
        f"{pose.reference.n_points} reference points)" in row, row
    assert "pose 1" in row
    given = [surfalign.score(pose.reference, pose.probe, pose.transform),
             surfalign.score(pose.reference, pose.reference)]
    texts = [t.get_text() for t in alignment_figure(given, width=600).texts]
    assert any("the poses as given on" in t for t in texts), texts
    assert not any("pose 1" in t or "best poses" in t for t in texts), texts


# ------------------------------------------------------------------- bad input

@pytest.mark.parametrize("fixture, fragment", BAD_INPUTS + [
    ("middle_record_bad_valence.sdf", "record 2 (pentavalent_nitrogen): RDKit cannot sanitise"),
])
def test_bad_probe_one_line_and_the_good_probes_of_the_run_written(tmp_path, fixture,
                                                                  fragment):
    bad = DATA / fixture
    out, js = tmp_path / "aligned.sdf", tmp_path / "align.json"
    proc = run_surfalign("align", REFERENCE, bad, GOOD, "-o", out, "--json", js)
    assert proc.returncode == 1, proc.stderr
    (line,) = stderr_lines(proc)
    assert line.startswith(f"surfalign: {bad}") and fragment in line, line
    doc = strict_json(js.read_text())
    (error,) = doc["errors"]
    assert error["source"] == str(bad) and error["message"] in line
    good = [m.GetProp("_Name") for m in Chem.SDMolSupplier(str(GOOD))]
    written = sdf_names(out)
    assert written[-len(good):] == good                   # every good probe, in order
    if fixture == "middle_record_bad_valence.sdf":        # its first and last records too
        assert written[:-len(good)] == ["ethanol", "phenol"]


def test_one_atom_molecules_align_as_spheres(tmp_path):
    chloride = DATA / "one_atom_chloride.sdf"
    out = tmp_path / "aligned.sdf"
    proc = run_surfalign("align", chloride, chloride, DATA / "one_atom.xyzr", "-o", out)
    assert proc.returncode == 0 and stderr_lines(proc) == [], proc.stderr
    mols = list(Chem.SDMolSupplier(str(out), removeHs=False))
    assert [m.GetNumAtoms() for m in mols] == [1, 1]
    reference_atom = np.array(Chem.MolFromMolFile(str(chloride)).GetConformer()
                              .GetAtomPosition(0))
    for mol in mols:
        assert int(mol.GetProp("surfalign_matched")) >= 3
        placed = np.array(mol.GetConformer().GetAtomPosition(0))
        assert np.linalg.norm(placed - reference_atom) < 0.5      # sphere onto sphere


def test_one_atom_probe_with_nothing_to_match_is_said_not_failed(tmp_path):
    # a chloride has no surface chemistry in common with the acetamide: no pose, a note
    proc = run_surfalign("align", REFERENCE, DATA / "one_atom_chloride.sdf", "--json",
                         tmp_path / "a.json")
    assert proc.returncode == 0
    doc = strict_json((tmp_path / "a.json").read_text())
    (result,) = doc["results"]
    for a in result["alignments"]:
        assert a["n_matched"] >= 3
    if not result["alignments"]:
        (line,) = stderr_lines(proc)
        assert "(chloride): no alignment matched 3 or more surface points" in line


def test_protein_sized_probe_refused_above_max_atoms_with_the_count(tmp_path):
    big = tmp_path / "lump.xyzr"
    protein_sized_xyzr(big)
    out = tmp_path / "aligned.sdf"
    proc = run_surfalign("align", REFERENCE, big, GOOD, "-o", out)
    assert proc.returncode == 1
    (line,) = stderr_lines(proc)
    assert line.startswith(f"surfalign: {big} record 1") and "1500 atoms" in line
    assert "--max-atoms 1000" in line
    assert len(sdf_names(out)) == 4


def test_protein_reference_refused_with_exit_2(tmp_path):
    # a protein-sized lump of atoms stands in for the receptor PDB that showed it
    receptor = tmp_path / "receptor.xyzr"
    protein_sized_xyzr(receptor)
    proc = run_surfalign("align", receptor, GOOD, "--json", tmp_path / "a.json")
    assert proc.returncode == 2 and proc.stdout == ""
    (line,) = stderr_lines(proc)
    assert line.startswith(f"surfalign align: reference {receptor} record 1") and \
        "1500 atoms" in line and "--max-atoms 1000" in line
    assert not (tmp_path / "a.json").exists()


@pytest.mark.parametrize("args, fragment", [
    (["--spacing", "-2"], "argument --spacing: must be a number > 0, got -2"),
    (["--probe", "0"], "argument --probe/--probe-radius: must be a number > 0, got 0"),
    (["--top", "0"], "argument --top: must be at least 1, got 0"),
    (["--max-atoms", "0"], "argument --max-atoms: must be at least 1, got 0"),
    (["--density", "inf"], "argument --density/--vertex-density: must be a number > 0"),
    (["--html", "-"], "--html needs a file name"),
])
def test_parameters_out_of_range_one_line_exit_2_nothing_written(tmp_path, args, fragment):
    out = tmp_path / "aligned.sdf"
    proc = run_surfalign("align", REFERENCE, GOOD, "-o", out, *args)
    assert proc.returncode == 2
    (line,) = stderr_lines(proc)
    assert fragment in line, line
    assert not out.exists()


@pytest.mark.parametrize("flag", ["--html", "--png", "--points-csv", "-o", "--json"])
def test_unwritable_output_reported_before_any_work(tmp_path, flag):
    name = {"--html": "f.html", "--png": "f.png", "--points-csv": "f.csv", "-o": "f.sdf",
            "--json": "f.json"}[flag]
    target = tmp_path / "no_such_dir" / name
    other = tmp_path / ("p.png" if flag != "--png" else "p.sdf")
    proc = run_surfalign("align", REFERENCE, GOOD, flag, target,
                         "--png" if flag != "--png" else "-o", other)
    assert proc.returncode == 2
    (line,) = stderr_lines(proc)
    assert "does not exist" in line and str(target) in line
    assert not other.exists()        # no work was done


def test_ply_dir_never_replaces_earlier_files(tmp_path):
    meshes = tmp_path / "m"
    meshes.mkdir()
    earlier = meshes / "toluene_pose1.ply"
    earlier.write_text("earlier result")
    proc = run_surfalign("align", REFERENCE, GOOD, "--ply-dir", meshes, "--json",
                         tmp_path / "a.json")
    assert proc.returncode == 2 and proc.stdout == ""
    (line,) = stderr_lines(proc)
    assert f"cannot write {earlier}: it exists" in line
    assert earlier.read_text() == "earlier result" and os.listdir(meshes) == [earlier.name]
    assert not (tmp_path / "a.json").exists()
    proc = run_surfalign("align", REFERENCE, GOOD, "--ply-dir", meshes, "--json",
                         tmp_path / "a.json", "--overwrite")
    assert proc.returncode == 0, proc.stderr
    read_ply(earlier)


def test_no_temporary_files_left_after_a_failed_run(tmp_path):
    out = tmp_path / "aligned.sdf"
    csv_path = tmp_path / "p.csv"
    proc = run_surfalign("align", REFERENCE, DATA / "empty.sdf", "-o", out, "--points-csv",
                         csv_path)
    assert proc.returncode == 2                     # no readable probe
    leftovers = [p.name for p in tmp_path.iterdir() if p.name.endswith(".tmp")]
    assert leftovers == []


def _run_with_terminal_stderr(*args):
    """Runs surfalign with stderr on a pseudo-terminal; (exit code, what it showed)."""
    import pty
    from conftest import surfalign_command
    master, slave = pty.openpty()
    proc = subprocess.Popen([*surfalign_command(), *map(str, args)], stdout=subprocess.PIPE,
                            stderr=slave, text=True)
    os.close(slave)
    shown = b""
    while True:
        try:
            chunk = os.read(master, 65536)
        except OSError:                 # the child closed the terminal
            break
        if not chunk:
            break
        shown += chunk
    proc.communicate(timeout=300)
    os.close(master)
    return proc.returncode, shown.decode("utf-8", "replace")


def test_progress_bar_on_a_terminal_and_not_with_quiet(tmp_path):
    code, shown = _run_with_terminal_stderr("align", REFERENCE, GOOD, "--json",
                                            tmp_path / "a.json")
    assert code == 0
    assert "[" in shown and "] 4/4 " in shown and " left" in shown, shown
    assert "\r\033[K" in shown                                   # the line is cleared
    code, shown = _run_with_terminal_stderr("align", REFERENCE, GOOD, "--json",
                                            tmp_path / "b.json", "--quiet")
    assert code == 0 and shown == ""


def test_output_that_is_an_input_is_refused_and_the_input_kept(tmp_path):
    library = tmp_path / "library.sdf"
    library.write_bytes(GOOD.read_bytes())
    proc = run_surfalign("align", REFERENCE, library, "-o", library)
    assert proc.returncode == 2
    (line,) = stderr_lines(proc)
    assert f"cannot write {library}: it is an input of this run" in line
    assert library.read_bytes() == GOOD.read_bytes()


def _embedded(smiles, name, seed=11):
    from rdkit.Chem import AllChem
    mol = Chem.AddHs(Chem.MolFromSmiles(smiles))
    AllChem.EmbedMolecule(mol, randomSeed=seed)
    mol.SetProp("_Name", name)
    return mol


def test_html_table_showed_the_paper_s_score_but_not_the_final_score_that_ranks():
    """The page's table had one score column, the paper's k/N·exp(−α·rmsd), while the
    poses are ranked by similarity: its poses looked out of order."""
    import re
    import surfalign
    from surfalign.html import alignment_page
    reference = surfalign.prepare(_embedded("CC(=O)NCc1ccc(O)cc1", "hydroxybenzyl_acetamide"))
    poses = surfalign.align(reference, _embedded("Oc1ccccc1", "phenol"), top=2)
    page = alignment_page(poses)
    header = re.search(r"<tr><th>probe</th>.*?</tr>", page, re.S).group(0)
    columns = re.findall(r"<th>(.*?)</th>", header)
    assert columns[:5] == ["probe", "pose", "similarity", "tversky", "paper's score"]
    rows = re.findall(r"<tr><td>phenol</td>(.*?)</tr>", page)
    assert len(rows) == len(poses)
    for row, a in zip(rows, poses):
        cells = re.findall(r"<td>(.*?)</td>", row)
        assert cells[:4] == [str(a.rank), f"{a.similarity:.3f}", f"{a.tversky:.3f}",
                             f"{a.score:.3f}"]


# What the page shows as text, the plotly SVG of the old page and the HTML of the new:
# per element its box and whether it lies within the window.
_LAYOUT_CHECK = """<script>
setTimeout(function () {
  function boxes(selector) {
    return Array.prototype.map.call(document.querySelectorAll(selector), function (e) {
      var r = e.getBoundingClientRect();
      return [r.left, r.top, r.right, r.bottom]; });
  }
  document.body.setAttribute('data-layout', JSON.stringify({
    width: window.innerWidth, scroll: document.documentElement.scrollWidth,
    menu: boxes('#surfalign-pose, .updatemenu-header-group').slice(0, 1),   // the poses'
    title: boxes('#surfalign-pose-title, .gtitle'),
    captions: boxes('.captions > div, .annotation-text'),
    table: boxes('table')}));
}, 3000);
</script></body>"""


@pytest.mark.skipif(CHROMIUM is None, reason="needs a headless Chromium to run the page")
@pytest.mark.parametrize("width", [700, 1400])
def test_html_pose_menu_covered_the_title_cut_off_and_captions_ran_together(tmp_path,
                                                                           width):
    """At 1400 px the pose menu lay over the start of the pose's title, which ran off
    the right edge ("80 ma"), and the middle view's caption ran into the right one's:
    plotly drew them as SVG, which does not wrap. With 40-character names, at a narrow
    window and a wide one, they now lie within the window and apart."""
    import surfalign
    from surfalign.html import alignment_page
    reference = surfalign.prepare(_embedded("CC(=O)NCc1ccc(O)cc1",
                                            "hydroxybenzyl_acetamide_reference_0123456"))
    poses = surfalign.align(reference, _embedded("Oc1ccccc1C(=O)O",
                                                 "jmc_23_salicylic_acid_analogue_long_nm"))
    page = tmp_path / "page.html"
    page.write_text(alignment_page(poses).replace("</body>", _LAYOUT_CHECK),
                    encoding="utf-8")
    proc = subprocess.run(
        [CHROMIUM, "--headless=new", "--no-sandbox", "--disable-gpu", "--use-gl=swiftshader",
         "--enable-unsafe-swiftshader", "--hide-scrollbars", f"--window-size={width},1000",
         "--virtual-time-budget=10000", "--dump-dom", page.as_uri()],
        capture_output=True, text=True, timeout=180)
    body = proc.stdout[proc.stdout.find("<body"):]
    layout = json.loads(body.split('data-layout="')[1].split('"')[0].replace("&quot;", '"'))
    assert layout["width"] == width and layout["scroll"] <= width   # nothing off the side
    boxes = {k: layout[k] for k in ("menu", "title", "captions", "table")}
    assert [len(boxes[k]) for k in ("menu", "title", "captions")] == [1, 1, 3], boxes
    every = [(k, b) for k in boxes for b in boxes[k]]
    for name, (left, top, right, bottom) in every:
        assert 0 <= left and right <= width, (name, left, right)
    for n, (name, a) in enumerate(every):
        for other, b in every[n + 1:]:
            apart = a[2] <= b[0] or b[2] <= a[0] or a[3] <= b[1] or b[3] <= a[1]
            assert apart, (name, a, other, b)


def test_points_csv_rows_of_two_probes_sharing_a_name_could_not_be_told_apart(tmp_path):
    """Two probes named alike gave rows with the same probe and rank: which point was
    whose could not be read from the CSV. Each row now names its record."""
    reference = tmp_path / "reference.sdf"
    probes = tmp_path / "probes.sdf"
    with Chem.SDWriter(str(reference)) as w:
        w.write(_embedded("CC(=O)NCc1ccc(O)cc1", "reference"))
    with Chem.SDWriter(str(probes)) as w:
        w.write(_embedded("Oc1ccccc1", "same"))
        w.write(_embedded("Cc1ccccc1", "same"))
    out = tmp_path / "points.csv"
    proc = run_surfalign("align", reference, probes, "--points-csv", out, "--quiet")
    assert proc.returncode == 0, proc.stderr
    with open(out, newline="") as f:
        rows = [r for r in csv.DictReader(f) if r["molecule"] == "probe"]
    by_record = {(r["source"], r["index"]) for r in rows}
    assert by_record == {(str(probes), "0"), (str(probes), "1")}
    first = [r for r in rows if r["index"] == "0"]
    assert [int(r["point"]) for r in first] == list(range(len(first)))


def test_picture_of_a_pqr_showed_an_h_nearest_a_carbon_as_polar_and_hid_a_long_o_h():
    """A picture of a molecule without bonds (PQR, XYZR) bonded an H to every atom
    within their covalent radii plus 0.45 Å, so an H 1.0 Å from a C and 1.18 Å from an O
    was drawn as a polar H, and an O-H of 1.45 Å (within the engine's 1.6 Å) was hidden:
    the picture disagreed with the engine, which types an H by its nearest heavy atom.
    The H's bond is now the engine's (bonded_heavy_atoms)."""
    from surfalign.chem import Molecule
    from surfalign.views import bonds, shown_atoms
    elements = ("C", "O", "H", "O", "H")
    xyz = np.array([[0.0, 0.0, 0.0],       # C
                    [2.0, 0.0, 0.0],       # O, 1.3 Å from the first H
                    [0.9, 0.436, 0.0],     # H: 1.0 Å from C, 1.18 Å from that O
                    [6.0, 0.0, 0.0],       # O alone
                    [7.45, 0.0, 0.0]])     # H 1.45 Å from it
    assert np.linalg.norm(xyz[2] - xyz[0]) == pytest.approx(1.0, abs=0.01)
    assert np.linalg.norm(xyz[2] - xyz[1]) == pytest.approx(1.18, abs=0.01)
    mol = Molecule(name="m", source="m.pqr", index=0, xyz=xyz, radii=np.full(5, 1.5),
                   elements=elements)
    pairs = {tuple(sorted(p)) for p in bonds(mol).tolist()}
    assert (0, 2) in pairs and (1, 2) not in pairs and (3, 4) in pairs
    assert shown_atoms(mol, bonds(mol)).tolist() == [True, True, False, True, True]
    parent = _engine.bonded_heavy_atoms(list(elements), xyz)
    assert parent.tolist() == [-1, -1, 0, -1, 3]


def test_align_score_only_scores_each_probe_where_it_lies(tmp_path):
    """`align --score-only`: each probe scored in the pose the file gives it, one pose,
    written unmoved, with the scores Python's surfalign.score gives; --top is refused
    beside it."""
    import surfalign
    from rdkit.Chem import AllChem
    mols = []
    for smiles, seed in (("CC(=O)Nc1ccc(O)cc1", 1), ("CC(=O)Nc1ccc(OC)cc1", 2),
                         ("Oc1ccccc1", 3)):
        mol = Chem.AddHs(Chem.MolFromSmiles(smiles))
        AllChem.EmbedMolecule(mol, randomSeed=seed)
        mols.append(mol)
    reference, probes = tmp_path / "ref.sdf", tmp_path / "probes.sdf"
    with Chem.SDWriter(str(reference)) as w:
        w.write(mols[0])
    with Chem.SDWriter(str(probes)) as w:
        for mol in mols[1:]:
            w.write(mol)
    out = tmp_path / "scored.sdf"
    proc = run_surfalign("align", reference, probes, "--score-only", "-o", out,
                         "--json", tmp_path / "s.json", "--quiet")
    assert proc.returncode == 0, proc.stderr
    scored = list(Chem.SDMolSupplier(str(out), removeHs=False))
    assert len(scored) == 2
    ref = surfalign.read_molecule(str(reference))
    for mol, given, record in zip(scored, mols[1:], surfalign.read_molecules(str(probes))):
        assert np.allclose(mol.GetConformer().GetPositions(),
                           given.GetConformer().GetPositions(), atol=1e-4)
        expected = surfalign.score(ref, record)     # the molecules as the files hold them
        assert float(mol.GetProp("surfalign_similarity")) == \
            pytest.approx(expected.similarity, abs=1e-6)
    record = json.loads((tmp_path / "s.json").read_text())
    assert record["parameters"]["score_only"] is True
    proc = run_surfalign("align", reference, probes, "--score-only", "--top", "3")
    assert proc.returncode == 2
    assert_one_line(proc.stderr, "--score-only scores the one pose")


def test_align_top_k_returned_fewer_poses_without_a_word(tmp_path):
    """`align --top 3` of a rigid probe gave one pose, with no word that fewer distinct
    poses than asked were found (the help says "at most"); a note now counts them."""
    from rdkit.Chem import AllChem
    mols = []
    for smiles in ("c1ccccc1O", "c1ccccc1N"):
        mol = Chem.AddHs(Chem.MolFromSmiles(smiles))
        AllChem.EmbedMolecule(mol, randomSeed=1)
        mols.append(mol)
    reference, probe = tmp_path / "ref.sdf", tmp_path / "probe.sdf"
    for path, mol in ((reference, mols[0]), (probe, mols[1])):
        with Chem.SDWriter(str(path)) as w:
            w.write(mol)
    proc = run_surfalign("align", reference, probe, "--top", "50", "-o", tmp_path / "o.sdf")
    assert proc.returncode == 0, proc.stderr
    n = len(list(Chem.SDMolSupplier(str(tmp_path / "o.sdf"))))
    assert n < 50
    assert "1 of 1 probe has fewer than 50 distinct poses" in proc.stderr
    proc = run_surfalign("align", reference, probe, "-o", tmp_path / "p.sdf")
    assert "distinct poses" not in proc.stderr


def test_score_only_of_probes_away_from_the_reference_gave_zeros_without_a_word(tmp_path):
    """`align ref.sdf probes.smi --score-only`: SMILES embedded at the origin, far from
    a reference in its crystal frame, scored 0.000 each with no word; a note now says
    that the poses are scored as given, in the reference's frame."""
    from rdkit.Chem import AllChem
    mol = Chem.AddHs(Chem.MolFromSmiles("c1ccccc1O"))
    AllChem.EmbedMolecule(mol, randomSeed=1)
    conf = mol.GetConformer()
    for i, p in enumerate(conf.GetPositions() + 30.0):
        conf.SetAtomPosition(i, p.tolist())
    reference = tmp_path / "ref.sdf"
    with Chem.SDWriter(str(reference)) as w:
        w.write(mol)
    probes = tmp_path / "p.smi"
    probes.write_text("c1ccccc1N aniline\n")
    proc = run_surfalign("align", reference, probes, "--score-only", "-o", tmp_path / "o.sdf")
    assert proc.returncode == 0, proc.stderr
    assert "1 of 1 probe share no surface or volume with the reference where they lie" \
        in proc.stderr


def test_summary_rows_of_two_probes_of_one_name_could_not_be_told_apart(tmp_path):
    # The bug: the same molecule from two files (or two compounds a series names alike)
    # gave two table rows of one name, with nothing to say which row was which file.
    mol = next(iter(Chem.SDMolSupplier(str(GOOD), removeHs=False)))
    name = mol.GetProp("_Name")
    for f in ("a.sdf", "b.sdf"):
        with Chem.SDWriter(str(tmp_path / f)) as w:
            w.write(mol)
    proc = run_surfalign("align", REFERENCE, tmp_path / "a.sdf", tmp_path / "b.sdf",
                         cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    rows = [line for line in proc.stdout.splitlines() if line.startswith(name[:10])]
    assert len(rows) == 2, proc.stdout
    assert "(a.sdf:1)" in rows[0] and "(b.sdf:1)" in rows[1], proc.stdout
    # a name no other probe has stays as it is
    proc = run_surfalign("align", REFERENCE, tmp_path / "a.sdf", cwd=tmp_path)
    assert "(a.sdf:1)" not in proc.stdout


def _align_signalled(tmp_path, signum, at: int, where: str = "between"):
    """`surfalign align` of six small probes with every output, in a subprocess that
    sends itself `signum` as a user would (Ctrl-C, SIGTERM): where="between", while the
    probe `at` (from 0) is fetched; where="writing", while the probe `at`'s points are
    being written (its files and records half done)."""
    import sys
    import textwrap
    smiles = [("toluene", "Cc1ccccc1"), ("phenol", "Oc1ccccc1"), ("anisole", "COc1ccccc1"),
              ("aniline", "Nc1ccccc1"), ("benzamide", "NC(=O)c1ccccc1"),
              ("xylene", "Cc1ccccc1C")]
    with Chem.SDWriter(str(tmp_path / "ref.sdf")) as w:
        w.write(_embedded("CC(=O)NCc1ccc(O)cc1", "reference"))
    with Chem.SDWriter(str(tmp_path / "probes.sdf")) as w:
        for name, s in smiles:
            w.write(_embedded(s, name))
    out = {"sdf": tmp_path / "ai.sdf", "json": tmp_path / "ai.json",
           "csv": tmp_path / "points.csv", "html": tmp_path / "ai.html",
           "png": tmp_path / "ai.png", "ply": tmp_path / "meshes"}
    args = ["align", str(tmp_path / "ref.sdf"), str(tmp_path / "probes.sdf"), "--threads",
            "1", "--top", "2", "-o", str(out["sdf"]), "--json", str(out["json"]),
            "--points-csv", str(out["csv"]), "--html", str(out["html"]), "--png",
            str(out["png"]), "--ply-dir", str(out["ply"])]
    script = textwrap.dedent(f"""
        import os, signal, sys
        from surfalign.cli import main, align
        from surfalign.views import PointsCsv
        real, add, seen = align._prepared_and_aligned, PointsCsv.add, []
        def stopping(*a, **k):
            for n, item in enumerate(real(*a, **k)):
                if n == {at} and {where!r} == "between":
                    os.kill(os.getpid(), {int(signum)})
                yield item
        def adding(self, alignment):
            seen.append(alignment.probe.name)
            if len(set(seen)) == {at} + 1 and {where!r} == "writing":
                os.kill(os.getpid(), {int(signum)})
            add(self, alignment)
        align._prepared_and_aligned, PointsCsv.add = stopping, adding
        sys.exit(main({args!r}))
        """)
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                          timeout=600)
    return proc, out, [name for name, _ in smiles]


@pytest.mark.parametrize("signum, status", [(2, 130), (15, 143)])
def test_align_ctrl_c_lost_every_pose(tmp_path, signum, status):
    """Ctrl-C (or SIGTERM) part way through `align` exited with "surfalign: interrupted"
    and wrote none of the outputs asked for; now each is written whole with the probes
    done, the same probes in every one, and stderr says how many and where."""
    proc, out, names = _align_signalled(tmp_path, signum, at=3)
    assert proc.returncode == status, proc.stderr
    done = names[:3]
    assert_one_line(proc.stderr, "surfalign align: interrupted after 3 of 6 probes; the "
                                 "outputs hold those: ", str(out["sdf"]), str(out["json"]),
                    str(out["csv"]), str(out["html"]), str(out["png"]))
    assert list(dict.fromkeys(sdf_names(out["sdf"]))) == done
    doc = strict_json(out["json"].read_text())
    assert [r["name"] for r in doc["results"]] == done and doc["complete"] is False
    with open(out["csv"], newline="") as f:
        assert list(dict.fromkeys(r["probe"] for r in csv.DictReader(f))) == done
    assert Image.open(out["png"]).size[0] > 100 and out["html"].stat().st_size > 1000
    meshes = sorted(p.name for p in out["ply"].iterdir())
    assert meshes and all(m.split("_pose")[0] in done + ["reference_reference.ply"]
                          for m in meshes), meshes
    assert not [p for p in tmp_path.rglob(".*.tmp")]
    assert "interrupted after 3 of 6 probes" in proc.stdout.splitlines()[0]


def test_align_ctrl_c_while_a_probe_was_written_kept_the_outputs_in_step(tmp_path):
    """A Ctrl-C that lands while one probe's records are being written (its SDF record,
    its points, its JSON record) is taken after them: every output holds that probe,
    none holds it in part."""
    proc, out, names = _align_signalled(tmp_path, 2, at=2, where="writing")
    assert proc.returncode == 130, proc.stderr
    done = names[:3]
    assert "interrupted after 3 of 6 probes" in proc.stderr
    assert list(dict.fromkeys(sdf_names(out["sdf"]))) == done
    assert [r["name"] for r in strict_json(out["json"].read_text())["results"]] == done
    with open(out["csv"], newline="") as f:
        assert list(dict.fromkeys(r["probe"] for r in csv.DictReader(f))) == done


def test_align_ctrl_c_before_any_probe_was_done_wrote_nothing_and_said_so(tmp_path):
    proc, out, _ = _align_signalled(tmp_path, 2, at=0)
    assert proc.returncode == 130, proc.stderr
    assert_one_line(proc.stderr, "surfalign align: interrupted before any probe was "
                                 "aligned: nothing written")
    # the --ply-dir directory is made before any work, as every run makes it; no file
    assert sorted(p.name for p in tmp_path.iterdir()) == ["meshes", "probes.sdf", "ref.sdf"]
    assert not list(out["ply"].iterdir())


def test_aligned_mol_lacked_the_score_properties_of_the_cli_sdf(tmp_path):
    """Alignment.aligned_mol() gave a Mol without the surfalign_ score properties that
    `surfalign align -o` writes for the same pose (and kept stale ones its record
    brought): it now carries the same, the SDF being written from it."""
    import surfalign
    reference = _embedded("CC(=O)NCc1ccc(O)cc1", "reference")
    probe = _embedded("Oc1ccccc1", "phenol")
    probe.SetProp("surfalign_similarity", "0.123")      # a stale one of an earlier run
    for name, mol in (("ref.sdf", reference), ("probe.sdf", probe)):
        with Chem.SDWriter(str(tmp_path / name)) as w:
            w.write(mol)
    proc = run_surfalign("align", tmp_path / "ref.sdf", tmp_path / "probe.sdf", "--top",
                         "2", "--threads", "1", "-o", tmp_path / "out.sdf", "--quiet")
    assert proc.returncode == 0, proc.stderr
    written = list(Chem.SDMolSupplier(str(tmp_path / "out.sdf"), removeHs=False))
    # the records as the command line reads them (coordinates to the SDF's decimals)
    ref_record, probe_record = (next(surfalign.read_molecules(tmp_path / f))
                                for f in ("ref.sdf", "probe.sdf"))
    poses = surfalign.align(surfalign.prepare(ref_record), probe_record, top=2)
    assert len(poses) == len(written) == 2
    for pose, w in zip(poses, written):
        mol = pose.aligned_mol()
        got = {n: mol.GetProp(n) for n in mol.GetPropNames() if n.startswith("surfalign_")}
        want = {n: w.GetProp(n) for n in w.GetPropNames() if n.startswith("surfalign_")}
        assert got == want and got["surfalign_rank"] == str(pose.rank)
        assert got["surfalign_reference"] == "reference"
