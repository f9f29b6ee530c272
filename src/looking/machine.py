"""What this process runs on: CPU model, usable cores, bf16 units, torch build.

A module of its own because both the runtime (the learner warns when bf16 autocast would
be emulated) and the benchmarks (every ``looking bench`` JSON records it) need it, and the
runtime must not import the benchmark package.
"""

from __future__ import annotations

import os
import platform
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import torch

#: The CPU flags that :func:`machine` reports: the vector extensions kernels are chosen by.
VECTOR_FLAGS = ("sse4_2", "avx", "avx2", "fma", "avx512f", "avx512_vnni", "avx512_bf16", "amx_tile", "amx_bf16")


def machine() -> dict[str, object]:
    """The CPU model, the cores this process may use, its vector units and the torch build.

    Rates differ several-fold between CPUs (bf16 autocast pays only where the CPU has bf16
    units, AMX or AVX512-BF16, and costs where it must emulate them), so every benchmark's
    JSON records the machine it ran on. ``cpu_isa`` lists the vector extensions that decide
    which kernels oneDNN and llvmpipe pick: two CPUs that differ in them round differently,
    so a seed repeats a training run bit for bit only on the same ones (docs/learning.md).
    """
    import torch

    cpuinfo = Path("/proc/cpuinfo")
    lines = cpuinfo.read_text(errors="replace").splitlines() if cpuinfo.exists() else []
    model = next((ln.split(":", 1)[1].strip() for ln in lines if ln.startswith("model name")), platform.processor())
    flags = next((ln.split(":", 1)[1].split() for ln in lines if ln.startswith("flags")), [])
    return {
        "cpu_model": model or platform.machine(),
        "cpus_usable": len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count(),
        "cpu_bf16": any(f in flags for f in ("avx512_bf16", "amx_bf16")),
        "cpu_isa": [f for f in VECTOR_FLAGS if f in flags],
        "torch": torch.__version__,
    }


#: The packages whose versions can change what a run learns under a seed (physics, rendering,
#: kernels, random streams); :func:`software` records them.
RESULT_PACKAGES = ("looking", "torch", "mujoco", "numpy", "gymnasium", "gymnasium-robotics")


def software() -> dict[str, str | None]:
    """The installed version of each of :data:`RESULT_PACKAGES` (None: not installed). A run
    keeps them in its ``summary.json``: two runs under one seed repeat each other bit for bit
    only on the same versions, and an install can change them."""
    from importlib import metadata

    versions: dict[str, str | None] = {}
    for name in RESULT_PACKAGES:
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = None
    return versions


def resolve_device(name: str) -> torch.device:
    """The torch device ``RunConfig.device`` names: ``auto`` means CUDA when available, else CPU."""
    import torch

    from looking.errors import ConfigError

    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if name.startswith("cuda") and not torch.cuda.is_available():
        raise ConfigError(f"RunConfig.device={name!r} but CUDA is not available here; use --device cpu")
    return torch.device(name)
