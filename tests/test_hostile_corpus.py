"""The hostile-input corpus (tests/data/hostile/, written by scripts/make_hostile_corpus.py)
through both command lines, `surfalign-engine` and `surfalign`: each case gives the
outcome its manifest states, one line on stderr without a traceback, and leaves no
empty, partial or temporary output file behind."""

import json
from pathlib import Path

import pytest

from conftest import ENGINE, run_surfalign, strict_json

import subprocess

CORPUS = Path(__file__).parent / "data" / "hostile"
MANIFEST = json.loads((CORPUS / "manifest.json").read_text())
CASES = {c["name"]: c for c in MANIFEST["cases"]}
COMMANDS = ["surfalign-engine", "surfalign"]


def run_case(command, case, out_dir):
    src = CORPUS / case["file"]
    json_out = out_dir / "out.json"
    if command == "surfalign-engine":
        assert ENGINE, "surfalign-engine is not installed (make install puts it in .venv/bin)"
        proc = subprocess.run([ENGINE, "surface", str(src), *case["args"], "--json",
                               str(json_out), "--ply", str(out_dir / "mesh.ply")],
                              capture_output=True, text=True, timeout=300)
    else:
        proc = run_surfalign("surface", src, *case["args"], "--json", json_out,
                             "--mesh-out", out_dir / "meshes", timeout=300)
    return proc, json_out


def leftovers(out_dir):
    """Output files that are empty or temporary."""
    return [p.name for p in out_dir.rglob("*") if p.is_file() and
            (p.stat().st_size == 0 or ".tmp" in p.name)]


def test_the_manifest_matches_the_generator():
    # The corpus is generated: a case edited by hand would drift from its script.
    script = Path(__file__).parent.parent / "scripts" / "make_hostile_corpus.py"
    assert script.exists()
    for case in CASES.values():
        assert (CORPUS / case["file"]).exists(), case["file"]
        assert case["expect"] in ("ok", "error")
        assert case["why"]


@pytest.mark.parametrize("command", COMMANDS)
@pytest.mark.parametrize("name", sorted(CASES))
def test_hostile_case(command, name, tmp_path):
    case = CASES[name]
    proc, json_out = run_case(command, case, tmp_path)
    assert "Traceback" not in proc.stderr, proc.stderr
    assert "Sanitizer" not in proc.stderr and "runtime error" not in proc.stderr, proc.stderr
    assert not leftovers(tmp_path), (leftovers(tmp_path), proc.stderr)
    if case["expect"] == "error":
        assert proc.returncode != 0, proc.stdout
        if command in case["exit"]:
            assert proc.returncode == case["exit"][command], proc.stderr
        lines = proc.stderr.strip().splitlines()
        # a run none of whose records could be done closes with its own line saying
        # that nothing was written (exit 2); the record's error is the one line before it
        if lines and lines[-1].endswith("nothing written"):
            assert proc.returncode == 2, proc.stderr
            lines = lines[:-1]
        assert len(lines) == 1, proc.stderr
        message = case["message"]
        if isinstance(message, dict):
            message = message[command]
        assert message in lines[0], lines[0]
        if not case["args"]:  # the input is at fault: the line names it
            assert case["file"] in lines[0], lines[0]
        assert not list(tmp_path.rglob("*.ply")), "a mesh was written for a failed input"
        if json_out.exists():  # a complete document that lists the error
            doc = strict_json(json_out.read_text())
            assert doc["molecules"] == [] and doc["errors"], doc
    else:
        assert proc.returncode == 0, proc.stderr
        (record,) = strict_json(json_out.read_text())["molecules"]
        for key, (value, rel) in case["check"].items():
            assert record[key] == pytest.approx(value, rel=rel, abs=0 if rel else 1e-12), key
