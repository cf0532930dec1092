"""Where a benchmark ran: the package versions, the CPU and its cores, and the platform, for the record.

Timings are only comparable on the same host and versions; every benchmark
result carries these beside its figures.
"""

from __future__ import annotations

import importlib.metadata
import os
import platform
from typing import TypedDict

DISTRIBUTIONS: tuple[str, ...] = ("iiwa-mj", "mujoco", "numpy", "scipy", "osqp", "mink", "qpsolvers", "daqp")
"""The packages whose versions are recorded (those installed), after Python's."""


class Environment(TypedDict):
    """The host of a benchmark, as its JSON holds it."""

    versions: dict[str, str]
    cpu: str
    cores: int | None
    platform: str


def environment() -> Environment:
    """Package versions and the CPU, for the record."""
    versions = {"python": platform.python_version()}
    for dist in DISTRIBUTIONS:
        try:
            versions[dist] = importlib.metadata.version(dist)
        except importlib.metadata.PackageNotFoundError:
            continue
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    return Environment(versions=versions, cpu=cpu, cores=os.cpu_count(), platform=platform.platform())
