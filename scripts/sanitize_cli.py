"""Runs a sanitizer build of `surfalign-engine` (make test-sanitize, make test-tsan) on
the 13 SES reference molecules (surface and points; skipped, with a note, when
../shared/data is absent), on one alignment, and on every case of the hostile-input
corpus. Fails on any sanitizer report: the runtimes are set to stop at the first one
with their own exit status, so it cannot pass for a record error.

usage: python scripts/sanitize_cli.py BUILD/engine/surfalign-engine
"""
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
REFERENCE = ROOT.parent / "shared" / "data" / "ses_reference" / "molecules"
CORPUS = ROOT / "tests" / "data" / "hostile"
FINDING = 86  # the sanitizers' exit status (exitcode= below); the CLI uses 0-2
OPTIONS = f"halt_on_error=1:exitcode={FINDING}:print_stacktrace=1"
ENV = dict(os.environ,
           ASAN_OPTIONS=f"{OPTIONS}:detect_leaks=1:abort_on_error=0",
           UBSAN_OPTIONS=OPTIONS,
           TSAN_OPTIONS=f"{OPTIONS}:second_deadlock_stack=1")
MARKERS = ("Sanitizer", "runtime error:")


def runs(out: Path):
    """(label, argv) of every run; all write into `out` (main gives each --overwrite)."""
    if REFERENCE.is_dir():
        molecules = sorted(REFERENCE.glob("*.xyzr"))
        for m in molecules:
            yield f"surface {m.name}", ["surface", m, "--ply", out / "m.ply", "--json", out / "s.json"]
            yield f"points {m.name}", ["points", m, "--csv", out / "p.csv", "--json", out / "p.json"]
        pqr = {p.stem: p for p in REFERENCE.glob("*.pqr")}
        if "aspirin" in pqr and "ibuprofen" in pqr:
            yield "align aspirin ibuprofen", ["align", pqr["aspirin"], pqr["ibuprofen"],
                                              "--json", out / "a.json"]
    else:
        print(f"note: {REFERENCE} is absent: reference molecules skipped", flush=True)
    for case in json.loads((CORPUS / "manifest.json").read_text())["cases"]:
        yield f"corpus {case['name']}", ["surface", CORPUS / case["file"], *case["args"],
                                         "--ply", out / "c.ply", "--json", out / "c.json"]


def main(engine: str) -> int:
    failed = 0
    t0 = time.monotonic()
    with tempfile.TemporaryDirectory() as tmp:
        for label, argv in runs(Path(tmp)):
            # every run writes the same few files: --overwrite replaces the previous run's
            proc = subprocess.run([engine, *map(str, argv), "--overwrite"], capture_output=True,
                                  text=True, env=ENV, timeout=1800)
            finding = proc.returncode == FINDING or any(m in proc.stderr for m in MARKERS)
            if finding or proc.returncode < 0:
                failed += 1
                print(f"FAIL {label}: exit {proc.returncode}\n{proc.stderr}", flush=True)
            else:
                print(f"ok   {label} (exit {proc.returncode})", flush=True)
    print(f"{failed} failed, {time.monotonic() - t0:.0f} s")
    return 1 if failed else 0


if __name__ == "__main__":
    if len(sys.argv) != 2:
        sys.exit(__doc__)
    sys.exit(main(sys.argv[1]))
