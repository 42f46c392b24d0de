"""What the benchmark scripts share: where the data is, the machine and the versions
they ran with (for their JSON records), the median they report, the random rigid
motion they put molecules in and which molecules a K-conformer run leaves out. One copy
each; the tests have their own helper for the motion (tests/conftest.py
`random_rigid_motion`), as tests import only the package."""

from __future__ import annotations

import math
import os
import platform
import statistics
import subprocess
from importlib import metadata
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent
# The project's shared read-only data sits beside the repository (../shared/data).
DATA = REPO.parent / "shared" / "data"
CCDC = DATA / "ccdc_protein_ligand_complexes_2025_ligands" / "ligands"


def shape_align(ref, probe, colors: bool) -> float:
    """Aligns probe (in place) onto ref with rdShapeAlign as every benchmark runs it
    (shape: opt_param 1.0; shape + colour: 0.5); its score: shape, or (shape + colour)
    / 2. The one rule of the peer's score, so every script compares the same peer."""
    from rdkit.Chem import rdShapeAlign
    shape, color = rdShapeAlign.AlignMol(ref, probe, useColors=colors,
                                         opt_param=0.5 if colors else 1.0)
    return 0.5 * (shape + color) if colors else shape


def machine() -> dict:
    """Platform, CPU model (from /proc/cpuinfo where there is one), cores, Python."""
    cpu = platform.processor() or "?"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {"platform": platform.platform(), "cpu": cpu, "nproc": os.cpu_count(),
            "python": platform.python_version()}


def say(text):
    """A line of a script's printout, shown at once (runs take minutes)."""
    print(text, flush=True)


def generated_or_left_out(record, k: int, **options):
    """The k conformers surfalign generates from `record` (generate_conformers with
    `options`), or None when ETKDG builds none of its own: the record's coordinates
    kept as read (conformers.none_generated) or a record that cannot have any
    (InputError). Such a molecule is left out for every tool alike, as in the records
    before, with one "left out: why" line of the printout; the caller lists it in its
    JSON record."""
    import surfalign
    from surfalign.conformers import generate_conformers, none_generated
    try:
        conformers = generate_conformers(record, k, **options)
        why = none_generated(conformers)
    except surfalign.InputError as e:
        why = str(e)
    if why:
        say(f"left out: {why}")
        return None
    return conformers


def pin_to_one_cpu():
    """Runs the rest on one CPU (the first this process may use); returns it or None."""
    if not hasattr(os, "sched_setaffinity"):
        return None
    cpu = min(os.sched_getaffinity(0))
    os.sched_setaffinity(0, {cpu})
    return cpu


def median(values):
    """The median of the values that are numbers (None and NaN, a failed run, are left
    out); None when there are none."""
    values = [v for v in values if v is not None and math.isfinite(v)]
    return statistics.median(values) if values else None


PYTHON_PACKAGES = ("surfalign", "numpy", "rdkit", "matplotlib", "plotly")
DEBIAN_PACKAGES = ("libmetis-dev", "libembree-dev", "libopenmesh-dev")


def versions(**extra) -> dict:
    """The versions of the Python and Debian packages a run used (None when one is not
    installed), and the `extra` entries a script adds (its peers' versions)."""
    out = {}
    for name in PYTHON_PACKAGES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    for package in DEBIAN_PACKAGES:
        try:
            out[package] = subprocess.run(
                ["dpkg-query", "-W", "-f=${Version}", package], capture_output=True,
                text=True, timeout=10).stdout.strip() or None
        except (OSError, subprocess.SubprocessError):
            out[package] = None
    out.update(extra)
    return out


def random_motion(rng: np.random.Generator, max_shift: float = 10.0) -> tuple:
    """(R, t): a uniformly random proper rotation (QR of a Gaussian matrix with the signs
    of R's diagonal fixed, so that it is Haar-distributed, then det +1) and a
    translation of up to max_shift Å per axis. x -> x @ R.T + t."""
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q = q * np.sign(np.diag(r))
    if np.linalg.det(q) < 0:
        q[:, 0] = -q[:, 0]
    return q, rng.uniform(-max_shift, max_shift, size=3)


# Virtual-screening figures: scores of a library (higher is better) and which are actives.

def roc_auc(scores, active) -> float:
    """The probability that an active outscores a decoy (ties count a half)."""
    scores, active = np.asarray(scores, dtype=float), np.asarray(active, dtype=bool)
    a, d = scores[active], scores[~active]
    if not len(a) or not len(d):
        return float("nan")
    greater = (a[:, None] > d[None, :]).sum() + 0.5 * (a[:, None] == d[None, :]).sum()
    return float(greater / (len(a) * len(d)))


def auc_difference(scores_a, scores_b, active, repeats=2000, seed=0, level=0.95) -> tuple:
    """ROC AUC of scores_a less that of scores_b on the same molecules, with a paired
    bootstrap interval (actives and decoys resampled apart, each sample the same
    molecules for both): (difference, low, high). With tens of actives an AUC moves by
    a few hundredths from the sample alone; the interval says whether a difference is
    more than that."""
    a, b = np.asarray(scores_a, dtype=float), np.asarray(scores_b, dtype=float)
    active = np.asarray(active, dtype=bool)
    act, dec = np.flatnonzero(active), np.flatnonzero(~active)
    rng = np.random.default_rng(seed)
    diffs = np.empty(repeats)
    for k in range(repeats):
        pick = np.concatenate([rng.choice(act, len(act)), rng.choice(dec, len(dec))])
        diffs[k] = roc_auc(a[pick], active[pick]) - roc_auc(b[pick], active[pick])
    tail = (1.0 - level) / 2
    return (roc_auc(a, active) - roc_auc(b, active),
            float(np.quantile(diffs, tail)), float(np.quantile(diffs, 1 - tail)))


def enrichment(scores, active, fraction=0.01) -> float:
    """Actives among the top fraction of the ranking over those expected at random."""
    scores, active = np.asarray(scores, dtype=float), np.asarray(active, dtype=bool)
    n = max(1, int(round(fraction * len(scores))))
    top = np.argsort(-scores, kind="stable")[:n]
    return float(active[top].sum() / n / (active.sum() / len(active)))


def bedroc(scores, active, alpha=20.0) -> float:
    """BEDROC (Truchon & Bayly, J. Chem. Inf. Model. 2007), RDKit's implementation, of the
    ranking by score (ties in input order)."""
    from rdkit.ML.Scoring import Scoring
    scores, active = np.asarray(scores, dtype=float), np.asarray(active, dtype=bool)
    order = np.argsort(-scores, kind="stable")
    return float(Scoring.CalcBEDROC([[bool(active[k])] for k in order], 0, alpha))


def parse_option(text: str) -> tuple:
    """NAME=VALUE of a script's --option (an argparse type): (name, True/False, an int
    or a float); the one parser of the benchmark scripts' engine options."""
    import argparse
    if "=" not in text:
        raise argparse.ArgumentTypeError(f"expected NAME=VALUE, got '{text}'")
    k, v = text.split("=", 1)
    k = k.strip().replace("-", "_")
    low = v.strip().lower()
    if low in ("true", "false"):
        return k, low == "true"
    try:
        return k, int(v)
    except ValueError:
        pass
    try:
        return k, float(v)
    except ValueError:
        raise argparse.ArgumentTypeError(f"option {k}: expected a number or true/false, "
                                         f"got '{v}'") from None
