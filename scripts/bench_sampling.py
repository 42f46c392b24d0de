#!/usr/bin/env python3
"""How much a screen's score moves when the same conformer is sampled anew.

A prepared surface is a sampling: points placed by a farthest-point start and
relaxation, which a change of the coordinates far below any chemical meaning (the 4
decimals of a mol block) can rearrange. This script takes a prepared library
(`bench_screen.py`'s K = 1 library of DUD-E fabp4 by default: DUD-E's own records),
and prepares every conformer of a seeded sample of its molecules twice more, with the
library's own options:
  moved     the conformer moved by a random rigid motion (exactly: no rounding), the
            control: the sampling follows the molecule, so its score should not move;
  jittered  every coordinate moved by a uniform random amount within ±--jitter Å
            (default 5e-5, half the last decimal a mol block keeps).
Each version is aligned onto the crystal ligand as `surfalign screen` aligns it (the
library's query and matching options, top 1) and, with --option, under other matching
options too. Printed: the distribution of |score change| per conformer against the
stored surface, its SD beside the SD of the scores themselves (and the same two of the
volume term, which reads the pose alone, not the points: how much of the change is the
search landing elsewhere), the mean score, and (on
the whole library, --molecules 0) the ROC AUC / EF1 % / BEDROC20 each version gives
(molecules scored by their best record, as the screen does), with the time per
alignment.

    .venv/bin/python scripts/bench_screen.py --skip k10,throughput,speedup,dask,memory
    .venv/bin/python scripts/bench_sampling.py --molecules 300 \\
        --option refine_starts=6 --json bench_out/sampling.json
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_common import (REPO, bedroc, enrichment, machine, parse_option,  # noqa: E402
                          random_motion, roc_auc, versions)
from bench_screen import CRYSTAL, say  # noqa: E402

import surfalign  # noqa: E402
from surfalign import _engine  # noqa: E402
from surfalign.library import Library  # noqa: E402
from surfalign.screen import Screen  # noqa: E402


def parse_options(text: str) -> dict:
    """'refine_starts=6,max_starts=32' -> {'refine_starts': 6, 'max_starts': 32}."""
    return dict(parse_option(item) for item in filter(None, text.split(",")))


def versions_of(rows, stored: dict, jitter: float, seed: int, threads: int) -> dict:
    """{"stored", "moved", "jittered"}: one descriptor per row for each version."""
    def prepared(row, how):
        molecule = row.record()[0]      # read back as a screen of the library reads it
        # one stream per conformer, so a run is the same for any thread count
        rng = np.random.default_rng([seed, row.molecule, row.index, row.conformer])
        if how == "moved":
            rotation, shift = random_motion(rng)
            molecule.xyz = np.ascontiguousarray(molecule.xyz @ rotation.T + shift)
        else:
            molecule.xyz = np.ascontiguousarray(
                molecule.xyz + rng.uniform(-jitter, jitter, molecule.xyz.shape))
        return surfalign.prepare(molecule, **{**stored, "keep_surface": False,
                                              "threads": 1}).descriptor()

    out = {"stored": [r.surface().descriptor for r in rows]}
    with ThreadPoolExecutor(max_workers=max(1, threads)) as pool:
        for how in ("moved", "jittered"):
            out[how] = list(pool.map(lambda r: prepared(r, how), rows))
    return out


def figures(rows, scores: np.ndarray) -> dict:
    """ROC AUC / EF1 % / BEDROC20 of the molecules (best record of each) by scores."""
    best, active = {}, {}
    for row, s in zip(rows, scores):
        key = (row.source, row.molecule)
        best[key] = max(best.get(key, -np.inf), s)
        active[key] = "actives_final" in row.source
    keys = list(best)
    s = np.array([best[k] for k in keys])
    a = np.array([active[k] for k in keys])
    if a.all() or not a.any():
        return {}
    return {"roc_auc": roc_auc(s, a), "ef1": enrichment(s, a), "bedroc20": bedroc(s, a)}


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--library", default=str(REPO / "build" / "bench_screen" / "dude_k1.surf"),
                   help="a prepared library of DUD-E fabp4 (bench_screen.py's K = 1 one)")
    p.add_argument("--molecules", type=int, default=300,
                   help="molecules sampled (0: every molecule, and the enrichment figures)")
    p.add_argument("--jitter", type=float, default=5e-5, help="Å, per coordinate")
    p.add_argument("--option", action="append", default=[], metavar="NAME=V[,NAME=V]",
                   help="other matching options to measure as well (repeatable)")
    p.add_argument("--seed", type=int, default=20261224)
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--json", metavar="FILE")
    args = p.parse_args(argv)
    library = Path(args.library)
    if not library.exists():
        raise SystemExit(f"needs {library}: run scripts/bench_screen.py first (or give "
                         "--library)")
    settings = [{}] + [parse_options(o) for o in args.option]
    run = Screen(str(CRYSTAL), str(library), top=0, threads=1)
    query = run.query[0].descriptor()
    with Library(str(library)) as lib:
        stored = lib.options
        rows = lib.rows()
    molecules = sorted({(r.source, r.molecule) for r in rows})
    if args.molecules:
        rng = np.random.default_rng(args.seed)
        chosen = {molecules[i] for i in rng.choice(len(molecules), min(args.molecules,
                                                                       len(molecules)),
                                                   replace=False)}
        rows = [r for r in rows if (r.source, r.molecule) in chosen]
    say(f"{len(rows)} conformers of {len({(r.source, r.molecule) for r in rows})} "
        f"molecules of {library.name}")
    t0 = time.perf_counter()
    surfaces = versions_of(rows, stored, args.jitter, args.seed, args.threads)
    say(f"prepared twice more in {time.perf_counter() - t0:.0f} s")
    record = {"script": "scripts/bench_sampling.py", "machine": machine(),
              "versions": versions(), "date": time.strftime("%Y-%m-%d"),
              "args": {**vars(args), "library": library.name},
              "conformers": len(rows), "settings": []}
    say(f"\n{'matching options':32s} {'version':9s} {'|change| median':>15s} {'p90':>7s} "
        f"{'p99':>7s} {'SD change':>9s} {'SD score':>8s} {'mean':>7s} {'ms/align':>8s}"
        f" {'volume term: SD change, SD':>27s}"
        + ("   AUC / EF1 % / BEDROC20" if not args.molecules else ""))
    for s in settings:
        aligner = _engine.Aligner(query, **{**run.settings.matching, **s})

        def one(d):     # the final score and the volume term (the pose alone decides it)
            result = aligner.align(d)
            return (float(result[0]["similarity"]), float(result[0]["volume_similarity"])) \
                if result else (0.0, 0.0)

        label = ",".join(f"{k}={v}" for k, v in s.items()) or "the screen's"
        entry = {"options": s, "versions": {}}
        scores, volume, seconds = {}, {}, {}
        with ThreadPoolExecutor(max_workers=max(1, args.threads)) as pool:
            for how, descriptors in surfaces.items():
                t0 = time.process_time()
                both = np.array(list(pool.map(one, descriptors)))
                seconds[how] = (time.process_time() - t0) / len(descriptors)
                scores[how], volume[how] = both[:, 0], both[:, 1]
        for how in ("stored", "moved", "jittered"):
            change = np.abs(scores[how] - scores["stored"])
            v = {"abs_change_quantiles": {q: float(np.quantile(change, float(q)))
                                          for q in ("0.5", "0.9", "0.99")},
                 "sd_change": float(np.std(scores[how] - scores["stored"])),
                 "volume_term_sd_change": float(np.std(volume[how] - volume["stored"])),
                 "volume_term_sd": float(np.std(volume[how])),
                 "sd_score": float(np.std(scores[how])),
                 "mean_score": float(np.mean(scores[how])),
                 "cpu_ms_per_alignment": 1e3 * seconds[how]}
            if not args.molecules:
                v["enrichment"] = figures(rows, scores[how])
            entry["versions"][how] = v
            q = v["abs_change_quantiles"]
            e = v.get("enrichment")
            say(f"{label:32s} {how:9s} {q['0.5']:15.4f} {q['0.9']:7.4f} {q['0.99']:7.4f} "
                f"{v['sd_change']:9.4f} {v['sd_score']:8.4f} {v['mean_score']:7.4f} "
                f"{v['cpu_ms_per_alignment']:8.2f} {v['volume_term_sd_change']:19.4f} "
                f"{v['volume_term_sd']:7.4f}"
                + (f"   {e['roc_auc']:.3f} / {e['ef1']:.1f} / {e['bedroc20']:.3f}" if e else ""))
        record["settings"].append(entry)
    say("(ms/align: CPU ms of the process per alignment, every thread's)")
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(record, indent=1))
        say(f"\nwritten: {args.json}")


if __name__ == "__main__":
    main()
