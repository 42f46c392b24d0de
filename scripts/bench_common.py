"""What the benchmark scripts share: the machine they ran on, for their JSON records."""

import os
import platform
from pathlib import Path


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


REPO = Path(__file__).resolve().parent.parent
DATA = REPO.parent / "shared" / "data"
CCDC = DATA / "ccdc_protein_ligand_complexes_2025_ligands" / "ligands"


def median(values):
    """The median of the values that are not None (None when there are none)."""
    values = sorted(v for v in values if v is not None)
    if not values:
        return None
    mid = len(values) // 2
    return values[mid] if len(values) % 2 else 0.5 * (values[mid - 1] + values[mid])


def versions() -> dict:
    """surfalign, numpy, rdkit and the Debian packages of METIS, Embree and OpenMesh."""
    import subprocess
    from importlib import metadata
    out = {}
    for name in ("surfalign", "numpy", "rdkit"):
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


def pin_to_one_cpu():
    """Runs the rest on one CPU (the first this process may use); returns it or None."""
    if not hasattr(os, "sched_setaffinity"):
        return None
    cpu = min(os.sched_getaffinity(0))
    os.sched_setaffinity(0, {cpu})
    return cpu
