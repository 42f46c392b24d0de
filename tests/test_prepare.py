"""The engine's preparation (surfalign/prepare.hpp) as both front ends use it: one path
from atoms and their chemistry to a descriptor, the same through Python and through
surfalign-engine, for any thread count, refused when two were prepared differently."""

import json
import pickle
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from rdkit import Chem
from rdkit.Chem import AllChem

import surfalign
from surfalign import _engine
from conftest import run_engine

DESCRIPTOR_ARRAYS = ("points", "normals", "point_class", "potential", "lipophilicity",
                     "shape_index", "atom_xyz", "atom_type", "ses_atoms", "ses_radii",
                     "point_area")


def embedded(smiles, seed=7, n_conformers=1):
    mol = Chem.AddHs(Chem.MolFromSmiles(smiles))
    params = AllChem.ETKDGv3()
    params.randomSeed = seed
    ids = AllChem.EmbedMultipleConfs(mol, n_conformers, params)
    assert len(ids) == n_conformers
    mol.SetProp("_Name", smiles)
    return mol


def write_pqr(path, mol, names=None):
    """A PQR of an RDKit molecule: Gasteiger charges, Bondi radii, names element+index."""
    from rdkit.Chem import rdPartialCharges
    rdPartialCharges.ComputeGasteigerCharges(mol)
    radii = {"H": 1.1, "C": 1.7, "N": 1.55, "O": 1.52, "S": 1.8, "F": 1.47, "Cl": 1.75}
    xyz = mol.GetConformer().GetPositions()
    lines = []
    for i, atom in enumerate(mol.GetAtoms()):
        name = names[i] if names else f"{atom.GetSymbol().upper()}{i + 1}"
        q = atom.GetDoubleProp("_GasteigerCharge")
        x, y, z = xyz[i]
        lines.append(f"ATOM  {i + 1:5d} {name:<4s} LIG     1    {x:8.3f}{y:8.3f}{z:8.3f} "
                     f"{q:8.4f} {radii[atom.GetSymbol()]:7.4f}")
    path.write_text("\n".join(lines) + "\nEND\n")
    return path


def assert_same_descriptor(a, b, atol=0.0):
    for key in DESCRIPTOR_ARRAYS:
        x, y = np.asarray(getattr(a, key)), np.asarray(getattr(b, key))
        assert x.shape == y.shape, key
        assert np.allclose(x, y, rtol=0, atol=atol), key
    assert a.fingerprint == b.fingerprint and a.probe_radius == b.probe_radius


def test_fingerprint_differs_so_aligning_is_an_error():
    mol = embedded("CC(=O)Nc1ccc(O)cc1")
    coarse = surfalign.prepare(mol, spacing=2.0)
    fine = surfalign.prepare(mol, spacing=1.5)
    assert coarse.fingerprint != fine.fingerprint
    assert "spacing=2" in coarse.fingerprint and surfalign.__version__ in coarse.fingerprint
    with pytest.raises(ValueError, match="prepared with different options.*spacing"):
        surfalign.align(coarse, fine)
    with pytest.raises(ValueError, match="prepared with different options"):
        surfalign.Aligner(coarse).align(fine)
    # the same options: aligned as before
    assert surfalign.align(coarse, surfalign.prepare(mol, spacing=2.0))


def test_prepare_many_is_bitwise_the_same_for_any_thread_count():
    mols = [embedded(s) for s in ("CCO", "c1ccccc1O", "CC(=O)Nc1ccc(O)cc1", "CCN")]
    one = surfalign.prepare_many(mols, threads=1)
    two = surfalign.prepare_many(mols, threads=2)
    three = surfalign.prepare_many(mols, threads=3)
    for a, b, c in zip(one, two, three):
        for key in DESCRIPTOR_ARRAYS:
            x = np.asarray(getattr(a.descriptor(), key))
            assert x.tobytes() == np.asarray(getattr(b.descriptor(), key)).tobytes(), key
            assert x.tobytes() == np.asarray(getattr(c.descriptor(), key)).tobytes(), key
        assert a.surface.faces.tobytes() == b.surface.faces.tobytes()
    # and prepare() of one molecule gives the same
    assert_same_descriptor(surfalign.prepare(mols[2]).descriptor(), one[2].descriptor())


def test_prepare_many_reports_a_bad_molecule_and_goes_on():
    good = embedded("CCO")
    out = surfalign.prepare_many([good, "not a molecule", good], threads=2)
    assert isinstance(out[0], surfalign.PreparedMolecule)
    assert isinstance(out[1], TypeError)
    assert isinstance(out[2], surfalign.PreparedMolecule)


def test_prepare_many_in_chunks_perceived_while_the_engine_works_keeps_the_order():
    # one thread: chunks of 4, so 9 molecules take three, each perceived while the
    # engine prepares the one before; a bad record and a prepared one in between
    smiles = ("CCO", "CCN", "CCC", "c1ccccc1O", "CO", "CCCl", "OCCO", "CC#N")
    mols = [embedded(s) for s in smiles]
    done = surfalign.prepare(mols[0])
    out = surfalign.prepare_many([*mols[:5], "not a molecule", done, *mols[5:]], threads=1)
    assert isinstance(out[5], TypeError) and out[6] is done
    kept = [m for k, m in enumerate(out) if k not in (5, 6)]
    for mol, prepared in zip(mols, kept):
        assert prepared.molecule.name == mol.GetProp("_Name")
        assert_same_descriptor(prepared.descriptor(), surfalign.prepare(mol).descriptor())


def test_prepare_stream_takes_its_input_a_batch_ahead_and_yields_in_order():
    # one thread: batches of 4; when the first result is out, the first batch is done
    # and the second perceived (while the engine prepared the first), no more
    smiles = ("CCO", "CCN", "CCC", "CO", "CCCl", "OCCO", "CC#N", "CCS", "NCCO")
    mols = [embedded(s) for s in smiles]
    taken = []

    def source():
        for mol in mols:
            taken.append(mol)
            yield mol
    with pytest.raises(TypeError, match="unknown preparation option"):
        surfalign.prepare_stream(source(), threads=1, no_such_option=1)
    assert not taken
    stream = surfalign.prepare_stream(source(), threads=1)
    from surfalign.align import prepare_batch
    assert prepare_batch(1) == 4
    first = next(stream)
    assert len(taken) == 8
    out = [first, *stream]
    assert len(taken) == len(mols)
    assert [p.molecule.name for p in out] == list(smiles)
    for a, b in zip(out, surfalign.prepare_many(mols, threads=2)):
        assert_same_descriptor(a.descriptor(), b.descriptor())


def test_conf_id_prepares_that_conformer():
    mol = embedded("CCCCC(=O)Nc1ccccc1", n_conformers=3)
    ids = [c.GetId() for c in mol.GetConformers()]
    first = surfalign.prepare(mol)
    second = surfalign.prepare(mol, conf_id=ids[1])
    only_second = surfalign.prepare(Chem.Mol(mol, False, ids[1]))
    assert_same_descriptor(second.descriptor(), only_second.descriptor())
    assert not np.allclose(first.molecule.xyz, second.molecule.xyz)
    # the pose written is the conformer prepared, moved
    a = surfalign.align(first, second)[0]
    placed = a.aligned_mol().GetConformer().GetPositions()
    assert np.allclose(placed, surfalign.apply_transform(a.transform, second.molecule.xyz))
    with pytest.raises(ValueError, match="no conformer 99"):
        surfalign.prepare(mol, conf_id=99)


def test_prepared_molecule_pickles_with_read_only_views():
    p = surfalign.prepare(embedded("c1ccccc1CC(=O)O"))
    q = pickle.loads(pickle.dumps(p))
    assert_same_descriptor(p.descriptor(), q.descriptor())
    assert q.surface.faces.shape == p.surface.faces.shape
    assert q.seconds == p.seconds and q.parameters == p.parameters
    with pytest.raises(ValueError):
        p.points[0, 0] = 1.0                # a view onto the engine's array, read-only
    # keep_surface=False drops the mesh, not the points
    bare = surfalign.prepare(p.source_mol, keep_surface=False)
    assert bare.surface is None and bare.n_points == p.n_points


def test_pickle_of_an_earlier_state_version_was_said_to_be_of_another_surfalign_version():
    """A PreparedSurface pickled before surface_atoms (state version 2) was refused as
    "pickled by another surfalign version", though the version number (0.1.0) is the
    same: the message says which state version it is, which one this build reads, and
    what to do."""
    import struct
    state = surfalign.prepare(embedded("CCO")).prepared.__getstate__()
    (version,) = struct.unpack("<I", state[:4])
    old = struct.pack("<I", version - 1) + state[4:]
    restored = _engine.PreparedSurface.__new__(_engine.PreparedSurface)
    with pytest.raises(ValueError, match=rf"^a PreparedSurface pickled with state version "
                                         rf"{version - 1}, this surfalign \({surfalign.__version__}"
                                         rf"\) reads version {version}: prepare the molecule "
                                         r"again$"):
        restored.__setstate__(old)


def test_api_defaults_are_the_cli_defaults():
    import inspect
    from surfalign.cli import align as align_cli
    defaults = surfalign.prepare_defaults()
    parser = __import__("argparse").ArgumentParser()
    sub = parser.add_subparsers()
    align_cli.add_parser(sub, __import__("argparse").ArgumentParser(add_help=False))
    args = parser.parse_args(["align", "ref.sdf", "probe.sdf"])
    assert args.top == inspect.signature(surfalign.align).parameters["top"].default
    assert args.spacing == defaults["spacing"]
    assert args.probe_radius == defaults["probe_radius"]
    assert args.vertex_density == defaults["vertex_density"]


def test_cli_help_imports_neither_matplotlib_nor_plotly():
    code = ("import sys\n"
            "from surfalign.cli import main\n"
            "for command in ([], ['align'], ['points'], ['surface'], ['demo']):\n"
            "    try:\n"
            "        main([*command, '--help'])\n"
            "    except SystemExit:\n"
            "        pass\n"
            "print(sorted(m for m in ('matplotlib', 'plotly', 'PIL') if m in sys.modules))\n")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip().splitlines()[-1] == "[]"


def test_version_is_the_installed_package_s_without_importlib_metadata():
    # the engine's compiled version (pyproject.toml's, by the build) is the package's;
    # importing importlib.metadata for it was a third of `surfalign --help`
    import importlib.metadata
    assert surfalign.__version__ == importlib.metadata.version("surfalign")
    code = "import sys, surfalign; print('importlib.metadata' in sys.modules)"
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 0 and proc.stdout.strip() == "False", proc.stderr


def test_pqr_element_guessing_na_is_sodium_fe_is_iron_not_n_and_f():
    guess = _engine.element_from_atom_name
    assert guess("NA") == "Na" and guess("Na") == "Na" and guess("Na1") == "Na"
    assert guess("FE") == "Fe" and guess("Fe1") == "Fe"
    assert guess("N1") == "N" and guess("NZ") == "N" and guess("F3") == "F"
    assert guess("CA") == "C" and guess("HG") == "H" and guess("1HB") == "H"
    assert guess("CL2") == "Cl" and guess("Br") == "Br" and guess("123") == "X"


def test_pqr_sodium_is_no_nitrogen_in_either_front_end(tmp_path, engine):
    # sodium acetate: the Na named NA was read as a polar nitrogen by surfalign-engine
    mol = embedded("CC(=O)O")
    path = write_pqr(tmp_path / "acetic.pqr", mol)
    text = path.read_text().replace("END\n", "")
    text += "ATOM     99 NA   LIG     1       4.000   0.000   0.000   1.0000  1.0200\nEND\n"
    path.write_text(text)
    molecule = surfalign.read_molecule(path)
    assert molecule.elements[-1] == "Na"
    p = surfalign.prepare(molecule)
    assert p.atoms.flags[-1] == 0           # no N class, no donor/acceptor
    out = tmp_path / "descriptors.json"
    proc = run_engine(engine, "align", path, path, "--descriptors", out, "--json", tmp_path / "a.json")
    assert proc.returncode == 0, proc.stderr
    native = json.loads(out.read_text())[0]
    assert native["atom_type"] == [int(t) for t in p.atom_type]
    assert native["atom_type"][-1] == 5     # "other" group, not N/O


def test_python_and_engine_prepare_a_pqr_alike_array_by_array(tmp_path, engine):
    mols = [embedded("CC(=O)Nc1ccc(O)cc1"), embedded("OCCc1ccccc1[NH3+]")]
    paths = [write_pqr(tmp_path / f"m{i}.pqr", m) for i, m in enumerate(mols)]
    out = tmp_path / "descriptors.json"
    proc = run_engine(engine, "align", paths[0], paths[1], "--descriptors", out,
                      "--json", tmp_path / "a.json", "--threads", "2")
    assert proc.returncode == 0, proc.stderr
    native = json.loads(out.read_text())
    assert len(native) == 2
    for path, record in zip(paths, native):
        python = surfalign.prepare(surfalign.read_molecule(path)).descriptor()
        for key in DESCRIPTOR_ARRAYS:
            a = np.asarray(getattr(python, key), dtype=np.float64)
            b = np.asarray(record[key], dtype=np.float64).reshape(a.shape)
            assert np.allclose(a, b, rtol=0, atol=1e-9), key
        assert record["fingerprint"] == python.fingerprint
        assert record["probe_radius"] == python.probe_radius


def test_engine_align_threads_give_the_same_output_and_placed_pqr(tmp_path, engine):
    mols = [embedded(s) for s in ("CC(=O)Nc1ccc(O)cc1", "OCCc1ccccc1", "CCOC(=O)c1ccccc1",
                                  "NCc1ccccc1O")]
    paths = [write_pqr(tmp_path / f"m{i}.pqr", m) for i, m in enumerate(mols)]
    docs = []
    for threads in (1, 2):
        out = tmp_path / f"t{threads}.json"
        proc = run_engine(engine, "align", *paths, "--threads", threads, "--json", out,
                          "--out-dir", tmp_path / f"poses{threads}")
        assert proc.returncode == 0, proc.stderr
        doc = json.loads(out.read_text())
        for r in doc["results"]:
            for k in ("seconds_prepare", "seconds_align"):
                r.pop(k)
            for a in r["alignments"]:
                a.pop("pqr_file")
        doc["reference"].pop("seconds_prepare")
        docs.append(doc)
    assert docs[0] == docs[1]
    # the placed probe, read back, is the probe moved by the pose's transform
    first = docs[0]["results"][0]
    placed = surfalign.read_molecule(tmp_path / "poses1" / "m1_pose1.pqr")
    original = surfalign.read_molecule(paths[1])
    moved = surfalign.apply_transform(np.array(first["alignments"][0]["transform"]), original.xyz)
    assert np.allclose(placed.xyz, moved, atol=2e-3)
    assert placed.elements == original.elements


def test_surfalign_points_threads_give_the_same_points(tmp_path):
    from conftest import run_surfalign
    sdf = tmp_path / "three.sdf"
    writer = Chem.SDWriter(str(sdf))
    for s in ("CCO", "c1ccccc1O", "CC(=O)Nc1ccc(O)cc1"):
        writer.write(embedded(s))
    writer.close()
    docs = []
    for threads in (1, 2):
        out = tmp_path / f"points{threads}.json"
        proc = run_surfalign("points", sdf, "--threads", threads, "--json", out, "--quiet")
        assert proc.returncode == 0, proc.stderr
        doc = json.loads(out.read_text())
        docs.append([{k: v for k, v in m.items() if "seconds" not in k}
                     for m in doc["molecules"]])
    assert docs[0] == docs[1]


def test_surfalign_align_threads_give_the_same_output(tmp_path):
    # each probe is one task (perception, engine, alignment) on a worker: the poses,
    # their order and the bad record's place do not depend on the number of workers
    from conftest import run_surfalign
    align_dir = Path(__file__).parent / "data" / "align"
    outputs = []
    for threads in (1, 2):
        out, sdf = tmp_path / f"align{threads}.json", tmp_path / f"poses{threads}.sdf"
        proc = run_surfalign("align", align_dir / "reference_hydroxybenzyl_acetamide.sdf",
                             align_dir / "probes_moved_copy_bad_valence_analogue.sdf",
                             "--threads", threads, "--json", out, "-o", sdf, "--quiet")
        assert proc.returncode == 1, proc.stderr        # the bad-valence record fails
        doc = json.loads(out.read_text())
        outputs.append(([{k: v for k, v in r.items() if "seconds" not in k}
                         for r in doc["results"]], doc["errors"], sdf.read_text()))
    assert outputs[0] == outputs[1]
    assert len(outputs[0][1]) == 1 and len(outputs[0][0]) == 2


def test_rdkit_message_of_a_worker_thread_is_not_said_for_the_record_being_written():
    # surfalign align writes one record (its RDKit messages collected for it) while
    # worker threads perceive the next: what a worker's RDKit call says goes to the
    # block around, not to the record being written
    import threading
    from surfalign.chem import rdkit_messages
    with rdkit_messages() as around:
        with rdkit_messages(own_thread=True) as record:
            Chem.MolFromSmiles("C1CC")                       # unclosed ring, this thread
            worker = threading.Thread(target=Chem.MolFromSmiles, args=("c1cccc1N(",))
            worker.start()
            worker.join()
    assert record.lines and all("C1CC" in line or "unclosed" in line.lower()
                                for line in record.lines), record.lines
    assert around.lines and not any("C1CC" in line for line in around.lines), around.lines
    assert any("c1cccc1N(" in line for line in around.lines), around.lines


def test_threads_above_the_bound_were_taken_by_one_molecule_and_by_the_mesh():
    # the bound on threads was applied by prepare_many and the command lines, while
    # prepare() of one molecule and ses_mesh clamped any number silently (the mesh by
    # its own count of the cores); thread_count is now the one rule every stage calls
    xyz, radii = np.array([[0.0, 0.0, 0.0], [1.5, 0.0, 0.0]]), np.array([1.7, 1.7])
    for threads in (5000, -1):
        message = "at most 1024" if threads > 0 else "threads must be >= 0"
        with pytest.raises(ValueError, match=message):
            _engine.ses_mesh(xyz, radii, threads=threads)
        with pytest.raises(ValueError, match=message):
            surfalign.prepare(embedded("CCO"), threads=threads)
    assert _engine.ses_mesh(xyz, radii, threads=1024)["vertices"].shape[0] > 0


def test_threads_100000_failed_every_molecule_with_resource_temporarily_unavailable(
        tmp_path):
    # --threads is handed on to RDKit's embedding, which could not start 100000 threads
    # and failed each molecule of the run; the engine's bound now refuses such a number
    # before any work, in both command lines and in Python
    from conftest import ENGINE, run_surfalign
    import surfalign
    sdf = tmp_path / "one.sdf"
    writer = Chem.SDWriter(str(sdf))
    writer.write(embedded("CCO"))
    writer.close()
    surf = tmp_path / "lib.surf"
    proc = run_surfalign("prepare", sdf, "-o", surf, "--conformers", "2", "--threads",
                         "100000")
    assert proc.returncode == 2 and not surf.exists(), proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1, proc.stderr
    assert "--threads 100000: at most 1024 (0: one per core" in proc.stderr
    for command in (["screen", sdf, sdf, "--scores", tmp_path / "s.csv"],
                    ["points", sdf, "--json", tmp_path / "p.json"]):
        proc = run_surfalign(*command, "--threads", "1025")
        assert proc.returncode == 2 and "at most 1024" in proc.stderr, proc.stderr
    xyzr = tmp_path / "atom.xyzr"
    xyzr.write_text("0 0 0 1.7\n")
    proc = subprocess.run([ENGINE, "points", str(xyzr), "--threads", "5000"],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and "--threads 5000: at most 1024" in proc.stderr
    with pytest.raises(ValueError, match="at most 1024"):
        surfalign.prepare_many([surfalign.read_molecule(sdf)], threads=5000)
    proc = run_surfalign("points", sdf, "--threads", "1024", "--json", "-", "--quiet")
    assert proc.returncode == 0, proc.stderr
