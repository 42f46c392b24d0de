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
