"""Screening benchmark: enrichment on DUD-E fabp4 for surfalign and rdShapeAlign (same
conformers, same run), throughput on a prepared library, the two-core speed-up of a
screen, a two-worker Dask LocalCluster, preparation cost, bytes per conformer, peak
memory against libraries up to 10,000 conformers, and a projection to 1M molecules.

Data: ../shared/data/dude_fabp4/fabp4/ (crystal_ligand.mol2 as the query against
actives_final.mol2.gz and decoys_final.mol2.gz). Records with one name are one molecule
(DUD-E's protonation states of a compound; every tool takes its best over them).

  K = 1: the records as DUD-E gives them, every molecule. surfalign screens the
         prepared library (surfalign prepare); rdShapeAlign.AlignMol aligns the same
         records (shape only, and shape + colour with opt_param 0.5, scored by
         (shape + colour) / 2 as bench_align.py does).
  K = 10: 10 seeded ETKDG conformers (surfalign.conformers, RMSD-pruned at 0.5 Å) of each
         molecule's first record, written once to an SDF that every tool reads: all
         actives and a seeded sample of --k10-decoys decoy molecules; or, --k10-all,
         every molecule, prepared by `surfalign prepare --conformers 10` from the DUD-E
         files and every tool given the conformers stored in that library.

Work files (prepared libraries, conformer SDF) go to --work (default build/bench_screen)
and are reused: `surfalign prepare` continues a library it finds. Figures: ROC AUC,
EF1 % and BEDROC(20) of the molecule ranking; alignments/s per core (surfalign's engine
Aligner on prepared surfaces vs rdShapeAlign.AlignShapes on shapes from
PrepareConformer, alternated, median of --repeats); screen wall time with 1 and 2
threads; the same screen on a LocalCluster(n_workers=2, threads_per_worker=1); peak
RSS (VmHWM of a child process) of screens against libraries of 1,000 / 3,000 /
10,000 conformers (built from the K = 1 library's prepared rows, each copied under new
names: the rows are real prepared surfaces, duplicated to reach the size).

    python scripts/bench_screen.py --json bench_out/bench_screen.json
"""

from __future__ import annotations

import argparse
import gzip
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_common import (DATA, REPO, auc_difference, bedroc, enrichment,  # noqa: E402
                          generated_or_left_out, machine, median, parse_option, roc_auc,
                          say, shape_align, versions)

import surfalign  # noqa: E402
from surfalign import _engine  # noqa: E402
from surfalign.conformers import conformer_groups  # noqa: E402
from surfalign.library import Library, LibraryWriter  # noqa: E402
from surfalign.screen import Screen  # noqa: E402

DUDE = DATA / "dude_fabp4" / "fabp4"
CRYSTAL = DUDE / "crystal_ligand.mol2"
ACTIVES = DUDE / "actives_final.mol2.gz"
DECOYS = DUDE / "decoys_final.mol2.gz"


def surfalign_cli():
    script = Path(sys.executable).parent / "surfalign"
    return [str(script)] if script.exists() else [sys.executable, "-m", "surfalign"]


def rel(path: Path, work: Path) -> str:
    # the library stores each source as given; the same string resumes it
    return os.path.relpath(path, work)


# --prepare-option NAME=VALUE: preparation options every `surfalign prepare` of the run
# is given (as its flags); the in-process queries take the library's stored options
PREPARE_FLAGS: list = []


def prepare_flags(options: list) -> list:
    """`surfalign prepare` flags of (name, value) options (parse_option's:
    surface_hydrogens=false -> --no-surface-hydrogens, spacing=1.5 -> --spacing 1.5);
    the CLI refuses what it lacks."""
    flags = []
    for name, value in options:
        flag = name.replace("_", "-")
        if isinstance(value, bool):
            flags.append(f"--{'' if value else 'no-'}{flag}")
        else:
            flags += [f"--{flag}", str(value)]
    return flags


def query_of(library: Path, **options):
    """The crystal ligand prepared with the library's stored options, as a screen of it
    prepares its query."""
    with Library(str(library)) as lib:
        stored = lib.options
    return surfalign.prepare(surfalign.read_molecule(CRYSTAL),
                             **{**stored, **options, "keep_surface": False})


def prepare(work: Path, inputs, out: str, threads: int, extra=()) -> dict:
    """`surfalign prepare` (continuing the file if it exists): wall seconds, errors
    reported and what the library costs (prepare_cost)."""
    t0 = time.perf_counter()
    proc = subprocess.run([*surfalign_cli(), "prepare", *[rel(p, work) for p in inputs],
                           "-o", out, "--threads", str(threads), "--quiet", *extra,
                           *PREPARE_FLAGS],
                          cwd=work, capture_output=True, text=True)
    if proc.returncode not in (0, 1):
        raise SystemExit(f"surfalign prepare failed: {proc.stderr}")
    n_errors = len(proc.stderr.strip().splitlines()) if proc.stderr.strip() else 0
    return {"seconds_wall": time.perf_counter() - t0, "errors_reported": n_errors,
            **prepare_cost(work / out)}


# ------------------------------------------------------------------------- inputs

def dude_sample(n_decoys: int, seed: int) -> tuple:
    """(actives, decoys, sample): DUD-E's active and decoy molecules (ConformerGroups
    with records) and a seeded sample of n_decoys of the decoys, in file order; the one
    sample the K = 10 stage and bench_conformers.py draw."""
    actives = [g for g in conformer_groups(surfalign.read_molecules(ACTIVES)) if g.molecules]
    decoys = [g for g in conformer_groups(surfalign.read_molecules(DECOYS)) if g.molecules]
    rng = np.random.default_rng(seed)
    pick = sorted(rng.choice(len(decoys), min(n_decoys, len(decoys)), replace=False))
    return actives, decoys, [decoys[i] for i in pick]


def k10_sdf(work: Path, n_decoys: int, seed: int, k: int) -> tuple:
    """The K-conformer SDF of all actives and a seeded sample of decoy molecules (made
    once): (path, names of actives, sampled decoy count, total decoy molecules)."""
    from rdkit import Chem
    path = work / f"dude_k{k}_{n_decoys}_{seed}.sdf"
    meta = path.with_suffix(".json")
    if path.exists() and meta.exists():
        m = json.loads(meta.read_text())
        return path, set(m["actives"]), m["n_decoys"], m["n_decoys_all"]
    actives, decoys, pick = dude_sample(n_decoys, seed)
    tmp = path.with_suffix(".tmp")
    writer = Chem.SDWriter(str(tmp))
    t0 = time.perf_counter()
    n_conf = 0
    failed = []
    for g in actives + pick:
        conformers = generated_or_left_out(g.molecules[0], k)
        if conformers is None:
            failed.append(g.name)
            continue
        for conf in conformers:
            mol = Chem.Mol(conf.mol)
            mol.SetProp("_Name", g.name)
            writer.write(mol)
            n_conf += 1
    writer.close()
    os.replace(tmp, path)
    meta.write_text(json.dumps({"actives": [g.name for g in actives], "n_decoys": len(pick),
                                "n_decoys_all": len(decoys), "conformers": n_conf,
                                "not_embedded": failed,
                                "seconds_generate": time.perf_counter() - t0}))
    return path, {g.name for g in actives}, len(pick), len(decoys)


# ------------------------------------------------------------------------- scoring

def surfalign_scores(library: Path, threads: int) -> tuple:
    """(the ScreenResult of the crystal ligand against the library, wall seconds)."""
    t0 = time.perf_counter()
    result = surfalign.screen(str(CRYSTAL), str(library), top=0, threads=threads)
    seconds = time.perf_counter() - t0
    return result, seconds


def rdshape_score(crystal, mol, colors: bool) -> float:
    """rdShapeAlign's score of one conformer (a copy: mol stays where it is) on the
    crystal ligand (bench_common.shape_align)."""
    from rdkit import Chem
    return shape_align(crystal, Chem.Mol(mol), colors)


def rdshape_scores(groups_by_key: dict, crystal) -> dict:
    """Per molecule the best rdShapeAlign score over its conformers: shape, colour."""
    out = {"shape": {}, "color": {}}
    t = {"shape": 0.0, "color": 0.0}
    n = 0
    for key, mols in groups_by_key.items():
        for tool, colors in (("shape", False), ("color", True)):
            best = 0.0
            for mol in mols:
                t0 = time.perf_counter()
                score = rdshape_score(crystal, mol, colors)
                t[tool] += time.perf_counter() - t0
                best = max(best, score)
            out[tool][key] = best
        n += len(mols)
    return out, t, n


def library_molecules(library: Path) -> dict:
    """{(source, molecule): [RDKit Mol of each conformer]} from a .surf's mol blocks: the
    conformers every tool is given."""
    out = {}
    with Library(str(library)) as lib:
        for rows in lib.chunks(512):
            for r in rows:
                out.setdefault((r.source, r.molecule), []).append(r.record()[1])
    return out


def figures(keys, scores: dict, active: dict) -> dict:
    s = [scores.get(k, 0.0) for k in keys]
    a = [active[k] for k in keys]
    return {"auc": roc_auc(s, a), "ef1": enrichment(s, a, 0.01), "bedroc20": bedroc(s, a, 20.0)}


def enrichment_run(label: str, library: Path, active_of, threads: int,
                   scores_out: dict = None) -> dict:
    """The enrichment figures of surfalign and rdShapeAlign on one library; scores_out,
    when given, receives each tool's score of every molecule by (name, record index), and
    whether it is active ("active")."""
    from rdkit import Chem
    say(f"\n== enrichment, {label}: {library.name}")
    result, sec = surfalign_scores(library, threads)
    keys = [(h.source, h.index) for h in result.hits]
    sim = {(h.source, h.index): h.similarity for h in result.hits}
    tv = {(h.source, h.index): h.tversky for h in result.hits}
    active = {(h.source, h.index): active_of(h) for h in result.hits}
    say(f"surfalign screen: {len(keys)} molecules, {sum(h.n_conformers for h in result.hits)} "
        f"conformers in {sec:.1f} s on {threads} threads; errors {len(result.errors)}")
    crystal = Chem.MolFromMol2File(str(CRYSTAL), removeHs=False)
    mols = library_molecules(library)
    t0 = time.perf_counter()
    shape, tshape, n_align = rdshape_scores({k: mols[k] for k in keys}, crystal)
    say(f"rdShapeAlign: {n_align} conformers per mode in {time.perf_counter() - t0:.1f} s")
    out = {"n_molecules": len(keys), "n_actives": int(sum(active.values())),
           "n_decoys": int(len(keys) - sum(active.values())),
           "n_conformers": int(sum(h.n_conformers for h in result.hits)),
           "surfalign_screen_seconds": sec, "threads": threads,
           "scores": {"surfalign similarity": figures(keys, sim, active),
                      "surfalign tversky": figures(keys, tv, active),
                      "rdShapeAlign shape": figures(keys, shape["shape"], active),
                      "rdShapeAlign shape+colour": figures(keys, shape["color"], active)}}
    say(f"{'':28} {'ROC AUC':>8} {'EF1%':>7} {'BEDROC20':>9}")
    for tool, f in out["scores"].items():
        say(f"{tool:28} {f['auc']:>8.3f} {f['ef1']:>7.2f} {f['bedroc20']:>9.3f}")
    if scores_out is not None:
        names = {(h.source, h.index): (h.name, h.index) for h in result.hits}
        for tool, values in (("surfalign similarity", sim),
                             ("rdShapeAlign shape", shape["shape"]),
                             ("rdShapeAlign shape+colour", shape["color"]),
                             ("active", active)):
            scores_out[tool] = {names[k]: values.get(k, 0.0) for k in keys}
    # whether an AUC difference is more than the sample of actives moves it
    labels = [active[k] for k in keys]
    ours = [sim.get(k, 0.0) for k in keys]
    out["auc_difference_95"] = {}
    for tool, peer in (("rdShapeAlign shape", shape["shape"]),
                       ("rdShapeAlign shape+colour", shape["color"])):
        d, low, high = auc_difference(ours, [peer.get(k, 0.0) for k in keys], labels)
        out["auc_difference_95"][tool] = {"difference": d, "low": low, "high": high}
        say(f"surfalign similarity - {tool} ROC AUC: {d:+.3f} (paired bootstrap 95 %: "
            f"{low:+.3f} to {high:+.3f})")
    return out


# ------------------------------------------------------------------------- throughput

def restored(library: Path, n: int) -> list:
    with Library(str(library)) as lib:
        rows = lib.rows(0, n)
    return rows


def throughput(library: Path, n: int, repeats: int) -> dict:
    """Alignments per second on one core: the engine's Aligner on prepared surfaces
    (top 1, as a screen runs) against rdShapeAlign.AlignShapes on prepared shapes, the
    same molecules and conformers, the tools alternating in each repeat."""
    from rdkit import Chem
    from rdkit.Chem import rdShapeAlign
    say(f"\n== throughput on {n} prepared conformers, one thread, median of {repeats}")
    rows = restored(library, n)
    surfaces = [r.surface() for r in rows]
    mols = [r.record()[1] for r in rows]
    crystal = Chem.MolFromMol2File(str(CRYSTAL), removeHs=False)
    query = query_of(library, threads=1)
    options = {**surfalign.align_defaults(), "top_k": 1}
    times = {"surfalign": [], "shape": [], "color": []}
    cpu = {"surfalign": [], "shape": [], "color": []}
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        # built as a screen builds its query's, on the clock: its SES cells are set up
        # once for the whole library (many_probes)
        aligner = _engine.Aligner(query.descriptor(), many_probes=True, **options)
        for s in surfaces:
            aligner.align(s.descriptor)
        times["surfalign"].append(time.perf_counter() - t0)
        cpu["surfalign"].append(time.process_time() - c0)
        for label, colors, opt in (("shape", False, 1.0), ("color", True, 0.5)):
            o = rdShapeAlign.ShapeInputOptions()
            o.useColors = colors
            ref = rdShapeAlign.PrepareConformer(crystal, -1, o)
            probes = [rdShapeAlign.PrepareConformer(m, -1, o) for m in mols]
            t0, c0 = time.perf_counter(), time.process_time()
            for p in probes:
                rdShapeAlign.AlignShapes(ref, p, opt)
            times[label].append(time.perf_counter() - t0)
            cpu[label].append(time.process_time() - c0)
    rate = {k: n / median(v) for k, v in times.items()}
    rate_cpu = {k: n / median(v) for k, v in cpu.items()}
    say(f"alignments per wall second, one thread: surfalign {rate['surfalign']:.1f}, "
        f"rdShapeAlign shape {rate['shape']:.1f}, shape+colour {rate['color']:.1f}; per CPU "
        f"second: {rate_cpu['surfalign']:.1f}, {rate_cpu['shape']:.1f}, "
        f"{rate_cpu['color']:.1f} (surfalign / rdShapeAlign shape "
        f"{rate_cpu['surfalign'] / rate_cpu['shape']:.2f}x, per repeat "
        f"{', '.join(f'{b / a:.2f}' for a, b in zip(cpu['surfalign'], cpu['shape']))})")
    return {"n": n, "per_second_per_core": rate, "per_cpu_second": rate_cpu,
            "seconds": times, "cpu_seconds": cpu}


def prepare_cpu(library: Path, n: int) -> dict:
    """CPU seconds to prepare one conformer (RDKit perception and the engine, one
    thread): the conformers of the library's first n rows, from their mol blocks; CPU
    time, so the figure does not move with the machine's load as wall time does."""
    rows = restored(library, n)
    mols = [r.record()[0] for r in rows]
    with Library(str(library)) as lib:
        stored = lib.options
    t0, c0 = time.perf_counter(), time.process_time()
    for m in mols:
        surfalign.prepare(m, **{**stored, "keep_surface": False, "threads": 1})
    cpu, wall = time.process_time() - c0, time.perf_counter() - t0
    say(f"\n== preparation of {n} conformers on one thread: {cpu / n:.3f} CPU s per "
        f"conformer ({wall / n:.3f} s wall)")
    return {"n": n, "cpu_seconds_per_conformer": cpu / n, "wall_seconds_per_conformer": wall / n}


def subset_library(source: Path, out: Path, n_rows: int, copies_to: int = 0) -> Path:
    """A library of the first n_rows rows of source, or (copies_to > 0) source's rows
    copied under new names until copies_to rows (molecules kept whole); one left by a
    run whose source was prepared otherwise (--prepare-option) is made again, not
    screened as if it were a part of this source."""
    if out.exists():
        with Library(str(out)) as made, Library(str(source)) as lib:
            same = made.fingerprint == lib.fingerprint
        if same:
            return out
        say(f"{out.name}: of a library prepared with other options; made again")
        out.unlink()
    tmp = out.with_suffix(".tmp.surf")
    if tmp.exists():
        tmp.unlink()
    with Library(str(source)) as lib:
        fp, opts, conf = lib.fingerprint, lib.options, lib.conformers
        target = copies_to or n_rows
        with LibraryWriter(str(tmp), fp, opts, conf) as w:
            written, copy = 0, 0
            while written < target:
                for rows in lib.chunks(512):
                    keep = []
                    for r in rows:
                        if written + len(keep) >= target and r.conformer == 0:
                            break
                        if copy:
                            r.name = f"{r.name}_copy{copy}"
                            r.index += copy * 1_000_000
                            r.molecule += copy * 1_000_000
                        keep.append(r)
                    w.append(keep)
                    written += len(keep)
                    if written >= target:
                        break
                copy += 1
                if not copies_to:
                    break
    os.replace(tmp, out)
    return out


def timed_screen(library: Path, threads: int, scheduler=None, cpu: list = None) -> tuple:
    t0, c0 = time.perf_counter(), time.process_time()
    r = surfalign.screen(str(CRYSTAL), str(library), top=10, threads=threads,
                         scheduler=scheduler)
    if cpu is not None:
        cpu.append(time.process_time() - c0)
    return time.perf_counter() - t0, r


CONTROL_CHILD = """
import json, sys, time, surfalign
from surfalign import _engine
from surfalign.library import Library
with Library(sys.argv[2]) as lib:
    surfaces = [r.surface() for r in lib.rows(0, int(sys.argv[3]))]
    stored = lib.options
query = surfalign.prepare(surfalign.read_molecule(sys.argv[1]),
                          **{**stored, "keep_surface": False})
t0, c0 = time.perf_counter(), time.process_time()
aligner = _engine.Aligner(query.descriptor(), many_probes=True, top_k=1)
for s in surfaces:
    aligner.align(s.descriptor)
print(json.dumps({"wall": time.perf_counter() - t0, "cpu": time.process_time() - c0}))
"""


def cores_available(library: Path, n: int = 400) -> float:
    """The control for the speed-up: two separate processes (no GIL shared) aligning
    the same n conformers at once; the cores they got between them (CPU s / wall s)."""
    procs = [subprocess.Popen([sys.executable, "-c", CONTROL_CHILD, str(CRYSTAL),
                               str(library), str(n)], stdout=subprocess.PIPE, text=True)
             for _ in range(2)]
    runs = [json.loads(p.communicate()[0].strip().splitlines()[-1]) for p in procs]
    return sum(r["cpu"] / r["wall"] for r in runs)


def speedup(library: Path, repeats: int) -> dict:
    say(f"\n== screen wall time, 1 vs 2 threads ({library.name}), median of {repeats}")
    t1, t2, c1, c2, control = [], [], [], [], []
    load = os.getloadavg()[0]
    for _ in range(repeats):
        t1.append(timed_screen(library, 1, cpu=c1)[0])
        t2.append(timed_screen(library, 2, cpu=c2)[0])
        control.append(cores_available(library))
    # the part of a one-thread screen spent aligning (what the threads share out): the
    # speed-up two free cores would give by Amdahl's law, from wall times of one run
    # (the machine's load stretches both alike)
    t0 = time.perf_counter()
    run = Screen(str(CRYSTAL), str(library), top=10, threads=1)   # the query's preparation
    chunks = list(run.run())
    run.result()
    parallel = sum(c.seconds_align for c in chunks) / (time.perf_counter() - t0)
    amdahl = 1.0 / ((1.0 - parallel) + parallel / 2.0)
    s = median(t1) / median(t2)
    # CPU seconds over wall seconds: the cores the run kept busy (2 when both threads
    # ran all the time; less when the GIL, serial parts or other work held them)
    busy = median(c2) / median(t2)
    say(f"1 thread {median(t1):.1f} s, 2 threads {median(t2):.1f} s: speed-up {s:.2f}x "
        f"(per repeat: {', '.join(f'{a / b:.2f}' for a, b in zip(t1, t2))}); CPU s "
        f"{median(c1):.1f} and {median(c2):.1f}: {busy:.2f} cores busy with 2 threads; "
        f"load average {load:.1f} on {os.cpu_count()} cores; aligning is {parallel:.1%} "
        f"of a one-thread screen: {amdahl:.2f}x on two free cores by Amdahl's law; "
        f"control: two separate processes aligning at once got {median(control):.2f} cores "
        f"between them (per repeat {', '.join(f'{c:.2f}' for c in control)})")
    return {"aligning_fraction_1_thread": parallel, "amdahl_speedup_2": amdahl,
            "control_cores_two_processes": control, "seconds_1": t1, "seconds_2": t2, "cpu_seconds_1": c1, "cpu_seconds_2": c2,
            "speedup": s, "speedup_per_repeat": [a / b for a, b in zip(t1, t2)],
            "cores_busy_2_threads": busy, "load_average": load}


def dask_run(library: Path) -> dict:
    import distributed
    say(f"\n== the same screen on a LocalCluster(n_workers=2, threads_per_worker=1) "
        f"({library.name})")
    t_local, local = timed_screen(library, 2)
    t0 = time.perf_counter()
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster, \
            distributed.Client(cluster) as client:
        startup = time.perf_counter() - t0
        t_dask, remote = timed_screen(library, 1, scheduler=client)
    same = [(h.name, h.conformer) for h in local] == [(h.name, h.conformer) for h in remote]
    say(f"local (2 threads) {t_local:.1f} s, LocalCluster {t_dask:.1f} s (+{startup:.1f} s "
        f"to start it): {t_dask / t_local:.2f}x the local wall time; same ranking: {same}")
    return {"seconds_local_2_threads": t_local, "seconds_dask": t_dask,
            "seconds_cluster_start": startup, "ratio": t_dask / t_local,
            "same_ranking": same}


MEMORY_CHILD = """
import json, sys, time
from surfalign.screen import Screen

# VmHWM, not ru_maxrss: Linux keeps ru_maxrss across exec, so a child forked from a
# large benchmark process would report the parent's size; VmHWM is this process's own.
def status(key):
    for line in open("/proc/self/status"):
        if line.startswith(key + ":"):
            return int(line.split()[1]) / 1024

def peak():
    return status("VmHWM")

def now():
    return status("VmRSS")

t0 = time.perf_counter()
run = Screen(sys.argv[1], sys.argv[2], top=100, threads=2)    # imports, query prepared
before, during = peak(), []
for k, chunk in enumerate(run.run()):
    if k % 10 == 0:
        during.append(now())
r = run.result()
print(json.dumps({"seconds": time.perf_counter() - t0, "molecules": len(r.hits),
                  "conformers": sum(h.n_conformers for h in r.hits),
                  "max_rss_mb": peak(), "max_rss_before_screening_mb": before,
                  "rss_during_mb": [min(during), max(during)], "rss_end_mb": now()}))
"""


def memory(libraries: list) -> dict:
    say("\n== peak memory (VmHWM of a child process) of screens, 2 threads")
    out = []
    for lib in libraries:
        proc = subprocess.run([sys.executable, "-c", MEMORY_CHILD, str(CRYSTAL), str(lib)],
                              capture_output=True, text=True)
        if proc.returncode:
            raise SystemExit(proc.stderr)
        m = json.loads(proc.stdout.strip().splitlines()[-1])
        with Library(str(lib)) as l:
            m["rows"] = len(l)
        m["file_bytes"] = os.path.getsize(lib)
        out.append(m)
        say(f"{m['rows']:>6} conformers ({m['file_bytes'] / 1e6:.0f} MB): peak RSS "
            f"{m['max_rss_mb']:.0f} MB ({m['max_rss_before_screening_mb']:.0f} MB before the "
            f"library is read: imports and the query), RSS while screening "
            f"{m['rss_during_mb'][0]:.0f}-{m['rss_during_mb'][1]:.0f} MB, at the end "
            f"{m['rss_end_mb']:.0f} MB; {m['seconds']:.0f} s")
    if len(out) > 1:
        slope = (out[-1]["rss_end_mb"] - out[0]["rss_end_mb"]) / \
            (out[-1]["rows"] - out[0]["rows"]) * 1000
        say(f"slope of the RSS at the end: {slope:.2f} MB per 1,000 conformers (the scores "
            "of every molecule are kept; the surfaces of a chunk at a time)")
        return {"runs": out, "mb_per_1000_conformers": slope}
    return {"runs": out}


def prepare_cost(library: Path) -> dict:
    with Library(str(library)) as lib:
        n = len(lib)
        seconds = np.asarray(lib._file["conformers/seconds"][:n], dtype=float)
        points = np.asarray(lib._file["conformers/n_points"][:n], dtype=float)
    size = os.path.getsize(library)
    return {"conformers": n, "seconds_per_conformer_median": float(np.median(seconds)),
            "seconds_per_conformer_mean": float(seconds.mean()),
            "points_per_conformer_median": float(np.median(points)),
            "bytes_per_conformer": size / n, "file_bytes": size}


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--work", default=str(REPO / "build" / "bench_screen"))
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--k10-decoys", type=int, default=250,
                   help="decoy molecules sampled for K = 10 (0: skip K = 10)")
    p.add_argument("--k10-all", action="store_true",
                   help="K = 10 for every molecule: `surfalign prepare --conformers 10` of "
                        "the DUD-E files, whose stored conformers every tool is given "
                        "(instead of the --k10-decoys sample)")
    p.add_argument("--seed", type=int, default=20261218)
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--throughput-n", type=int, default=400)
    p.add_argument("--speedup-rows", type=int, default=0,
                   help="conformers of the K = 1 library the speed-up and LocalCluster "
                        "screens use (0: all; the query's preparation, serial, is then a "
                        "small part)")
    p.add_argument("--memory-sizes", default="1000,3000,10000")
    p.add_argument("--skip", default="", help="comma list of stages to skip: "
                   "k1,k10,throughput,speedup,dask,memory")
    p.add_argument("--prepare-option", type=parse_option, action="append", default=[],
                   metavar="NAME=VALUE",
                   help="a surfalign preparation option for every library (repeatable), "
                        "e.g. surface_hydrogens=false; use its own --work")
    p.add_argument("--json", metavar="FILE")
    p.add_argument("--update", action="store_true",
                   help="merge this run's stages into the JSON record that exists")
    args = p.parse_args(argv)
    PREPARE_FLAGS[:] = prepare_flags(args.prepare_option)
    skip = set(filter(None, args.skip.split(",")))
    if not DUDE.exists():
        raise SystemExit(f"needs {DUDE} (../shared/data/dude_fabp4)")
    work = Path(args.work)
    work.mkdir(parents=True, exist_ok=True)
    record = {"script": "scripts/bench_screen.py", "machine": machine(),
              "versions": versions(h5py=_version("h5py"), distributed=_version("distributed")),
              "date": time.strftime("%Y-%m-%d"), "args": _args_record(args)}

    k1 = work / "dude_k1.surf"
    say(f"== surfalign prepare (K = 1, every record) -> {k1}")
    record["prepare_k1"] = prepare(work, [ACTIVES, DECOYS], k1.name, args.threads)
    c = record["prepare_k1"]
    say(f"{c['conformers']} conformers; {c['seconds_per_conformer_median']:.3f} s per "
        f"conformer on one core (median; mean {c['seconds_per_conformer_mean']:.3f}); "
        f"{c['bytes_per_conformer'] / 1e3:.1f} kB per conformer in the file")

    def is_active_k1(hit):
        return "actives_final" in hit.source

    if "k1" not in skip:
        record["enrichment_k1"] = enrichment_run("K = 1 (DUD-E's records)", k1, is_active_k1,
                                                 args.threads)
    if args.k10_all and "k10" not in skip:
        k10 = work / "dude_k10_all.surf"
        say(f"\n== surfalign prepare --conformers 10 (every molecule) -> {k10}")
        record["prepare_k10"] = prepare(work, [ACTIVES, DECOYS], k10.name, args.threads,
                                        ("--conformers", "10"))
        record["enrichment_k10"] = enrichment_run("K = 10, every molecule", k10,
                                                  is_active_k1, args.threads)
    elif args.k10_decoys and "k10" not in skip:
        sdf, active_names, n_dec, n_dec_all = k10_sdf(work, args.k10_decoys, args.seed, 10)
        k10 = work / f"{sdf.stem}.surf"
        say(f"\n== surfalign prepare (K = 10 ETKDG conformers of all actives and {n_dec} of "
            f"{n_dec_all} decoy molecules, seed {args.seed}) -> {k10}")
        record["prepare_k10"] = prepare(work, [sdf], k10.name, args.threads)
        record["enrichment_k10"] = enrichment_run(
            f"K = 10 (all actives, {n_dec} of {n_dec_all} decoys, seeded)", k10,
            lambda h: h.name in active_names, args.threads)
        record["enrichment_k10"]["subsample"] = {"decoys": n_dec, "decoys_all": n_dec_all,
                                                 "seed": args.seed}
    if "throughput" not in skip:
        record["throughput"] = throughput(k1, args.throughput_n, args.repeats)
        record["prepare_cpu"] = prepare_cpu(k1, 100)
    sub = subset_library(k1, work / f"dude_k1_first{args.speedup_rows}.surf",
                         args.speedup_rows) if args.speedup_rows else k1
    if "speedup" not in skip:
        record["speedup"] = speedup(sub, max(2, args.repeats - 1))
    if "dask" not in skip:
        record["dask"] = dask_run(sub)
    if "memory" not in skip:
        libs = []
        for size in (int(s) for s in args.memory_sizes.split(",")):
            libs.append(subset_library(k1, work / f"dude_k1_x{size}.surf", 0, copies_to=size))
        record["memory"] = memory(libs)

    # the projection: 1M molecules x 10 conformers on 100 single-core workers
    if "throughput" in record:
        # CPU seconds per conformer: what a worker's core spends, whatever the load
        prep = record["prepare_cpu"]["cpu_seconds_per_conformer"]
        align = 1.0 / record["throughput"]["per_cpu_second"]["surfalign"]
        n = 1_000_000 * 10
        record["projection"] = {
            "conformers": n, "workers": 100, "seconds_prepare_per_conformer": prep,
            "seconds_align_per_conformer": align,
            "hours_prepare_and_screen": n * (prep + align) / 100 / 3600,
            "hours_screen_prepared": n * align / 100 / 3600,
            "library_terabytes": n * record["prepare_k1"]["bytes_per_conformer"] / 1e12}
        pr = record["projection"]
        say(f"\n== projection: 1M molecules x 10 conformers on 100 one-core workers: "
            f"prepare + screen {pr['hours_prepare_and_screen']:.1f} h, screen of the "
            f"prepared library {pr['hours_screen_prepared']:.1f} h; the library "
            f"{pr['library_terabytes'] * 1e3:.0f} GB")
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        if args.update and Path(args.json).exists():
            old = json.loads(Path(args.json).read_text())
            old.update({k: v for k, v in record.items() if k not in ("args",)})
            old.setdefault("args_updates", []).append(_args_record(args))
            record = old
        with open(args.json, "w") as f:
            json.dump(record, f, indent=1, default=float)
        say(f"\nwritten: {args.json}")


def _args_record(args) -> dict:
    """The arguments, the work folder relative to the repository (no machine path)."""
    out = dict(vars(args))
    try:
        out["work"] = os.path.relpath(out["work"], REPO)
    except ValueError:
        pass
    return out


def _version(name):
    from importlib import metadata
    try:
        return metadata.version(name)
    except metadata.PackageNotFoundError:
        return None


if __name__ == "__main__":
    main()
