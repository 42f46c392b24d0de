"""What the benchmark scripts share: the shared data's place, a random rigid motion, a
median that skips missing values, and the machine and versions they ran on, for their
JSON records."""

import os
import platform
import statistics
import subprocess
from importlib import metadata
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent
DATA = REPO.parent / "shared" / "data"
CCDC = DATA / "ccdc_protein_ligand_complexes_2025_ligands" / "ligands"


def median(values):
    values = [v for v in values if v is not None]
    return statistics.median(values) if values else None


def random_motion(rng) -> tuple:
    """(R, t): a uniformly random rotation (QR of a Gaussian matrix, det +1) and a
    translation of up to 10 Å per axis."""
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q = q * np.sign(np.diag(r))
    if np.linalg.det(q) < 0:
        q[:, 0] = -q[:, 0]
    return q, rng.uniform(-10.0, 10.0, size=3)


def versions(python_packages=("numpy", "rdkit", "matplotlib")) -> dict:
    """surfalign's, the Python packages' and the system libraries' versions."""
    import surfalign
    out = {"surfalign": surfalign.__version__}
    for name in python_packages:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    for package in ("libmetis-dev", "libembree-dev", "libopenmesh-dev"):
        try:
            out[package] = subprocess.run(
                ["dpkg-query", "-W", "-f=${Version}", package], capture_output=True,
                text=True, timeout=10).stdout.strip() or None
        except (OSError, subprocess.SubprocessError):
            out[package] = None
    return out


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


def pin_to_one_cpu():
    """Runs the rest on one CPU (the first this process may use); returns it or None."""
    if not hasattr(os, "sched_setaffinity"):
        return None
    cpu = min(os.sched_getaffinity(0))
    os.sched_setaffinity(0, {cpu})
    return cpu
