"""The engine's alignments alone, for profiling and for checking that a change meant for
speed leaves every result as it was.

Prepares the 13 PKA crystal ligands once (as bench_align.py's throughput section does:
spacing 2 Å, top_k 1, the engine's defaults), then aligns the 156 ordered pairs with one
Aligner per reference and writes every pose of every pair (transform, scores, matched
pairs, counts) to a JSON file. Two such files compare with --compare: a change of data
structures or loops must leave them equal to the bit.

Instruction counts, which a loaded machine does not change (build the module with
symbols and unstripped first, e.g. `SKBUILD_CMAKE_DEFINE="CMAKE_CXX_FLAGS_RELWITHDEBINFO=
-O3 -DNDEBUG -g" .venv/bin/python -m pip install --no-build-isolation --no-deps .
-C cmake.build-type=RelWithDebInfo -C install.strip=false`, the code of a Release build):

    valgrind --tool=callgrind --collect-atstart=no \\
      "--toggle-collect=surfalign::Aligner::align(surfalign::SurfaceDescriptor const&) const" \\
      .venv/bin/python scripts/profile_align.py --out after.json
    callgrind_annotate --inclusive=yes callgrind.out.<pid>
    .venv/bin/python scripts/profile_align.py --compare before.json after.json

(The whole signature: a pattern such as "Aligner::align(*" also matches the lambdas
defined inside align, and entering one toggles the collection off again, so their work
would go uncounted.)
"""

from __future__ import annotations

import argparse
import json
import pickle
import sys
import time
from pathlib import Path

import numpy as np

import surfalign
from surfalign import _engine

from bench_align import PKA, parse_option, pka_ligands
from bench_common import DATA


def ligands(cache: Path | None):
    """The prepared PKA ligands, from the cache file when given and present."""
    if cache is not None and cache.exists():
        with open(cache, "rb") as f:
            return pickle.load(f)
    prepared = [surfalign.prepare(m, spacing=2.0, keep_surface=False) for _, m in pka_ligands()]
    if cache is not None:
        with open(cache, "wb") as f:
            pickle.dump(prepared, f)
    return prepared


def run(prepared, options: dict, repeat: int = 1) -> tuple:
    """(every pair's poses as JSON-ready dicts, the seconds of each of `repeat` passes
    over the pairs); the poses are the last pass's."""
    descriptors = [p.descriptor() for p in prepared]
    aligners = [_engine.Aligner(d, **options) for d in descriptors]
    seconds = []
    for _ in range(repeat):
        out = []
        t0 = time.perf_counter()
        for i, aligner in enumerate(aligners):
            for j, probe in enumerate(descriptors):
                if i != j:
                    out.append(aligner.align(probe))
        seconds.append(time.perf_counter() - t0)
    plain = [[{k: np.asarray(v).tolist() if isinstance(v, np.ndarray) else v
               for k, v in pose.items()} for pose in poses] for poses in out]
    return plain, seconds


def compare(a_path: str, b_path: str) -> int:
    a, b = (json.loads(Path(p).read_text()) for p in (a_path, b_path))
    if len(a) != len(b):
        print(f"{a_path}: {len(a)} pairs, {b_path}: {len(b)}")
        return 1
    differ = [k for k, (x, y) in enumerate(zip(a, b)) if x != y]
    for k in differ[:5]:
        for p, q in zip(a[k], b[k]):
            keys = [key for key in p if p[key] != q.get(key)]
            print(f"pair {k}: {', '.join(keys)} differ")
        if len(a[k]) != len(b[k]):
            print(f"pair {k}: {len(a[k])} poses against {len(b[k])}")
    print(f"{len(differ)} of {len(a)} pairs differ")
    return 1 if differ else 0


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", metavar="FILE", help="write every pair's poses as JSON")
    p.add_argument("--cache", metavar="FILE", type=Path,
                   help="keep the prepared ligands in FILE between runs")
    p.add_argument("--option", type=parse_option, action="append", default=[],
                   metavar="NAME=VALUE",
                   help="an engine option (repeatable; top_k is 1 unless given)")
    p.add_argument("--repeat", type=int, default=1, metavar="N",
                   help="align the pairs N times in this process (enough samples for "
                        "a sampling profiler; every pass's seconds are printed)")
    p.add_argument("--compare", nargs=2, metavar=("A", "B"),
                   help="compare two --out files instead; exit 1 when they differ")
    args = p.parse_args(argv)
    if args.compare:
        return compare(*args.compare)
    if not PKA.exists():
        print(f"profile_align: needs the shared data ({DATA}); not found", file=sys.stderr)
        return 2
    options = {"top_k": 1, **dict(args.option)}
    if args.repeat < 1:
        p.error("--repeat must be at least 1")
    plain, seconds = run(ligands(args.cache), options, args.repeat)
    print(f"{len(plain)} alignments in {' '.join(f'{s:.3f}' for s in seconds)} s",
          file=sys.stderr)
    if args.out:
        Path(args.out).write_text(json.dumps(plain))
    return 0


if __name__ == "__main__":
    sys.exit(main())
