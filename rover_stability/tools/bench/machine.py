"""The machine facts of a benchmark run (JSON key ``machine``): CPU, cores, load, Python/numpy
versions, numpy's SIMD, the OPENBLAS_* / *_NUM_THREADS environment, numba's threads."""
from __future__ import annotations

import os
import platform
import sys
from pathlib import Path
from typing import Any

import numpy as np


def machine_facts() -> dict[str, Any]:
    """CPU, cores, load, Python/numpy versions, BLAS-related environment."""
    cpu = platform.processor() or "unknown"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    simd: dict[str, Any] = {}
    try:
        from numpy._core._multiarray_umath import __cpu_baseline__, __cpu_dispatch__, __cpu_features__

        simd = {
            "baseline": list(__cpu_baseline__),
            "dispatch_found": [f for f in __cpu_dispatch__ if __cpu_features__.get(f)],
        }
    except ImportError:
        pass
    env = {
        k: os.environ.get(k)
        for k in ("OPENBLAS_CORETYPE", "OPENBLAS_L2_SIZE", "OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")
    }
    return {
        "cpu_model": cpu,
        "cores": os.cpu_count(),
        "cores_available": len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count(),
        "platform": platform.platform(),
        "python": sys.version.split()[0],
        "numpy": np.__version__,
        "numpy_simd": simd,
        "blas_env": env,
        "loadavg_start": list(os.getloadavg()),
    }


def numba_threads(model: Any) -> int:
    """numba's thread count for the parallel batch (1 on the numpy backend)."""
    if model.backend != "numba":
        return 1
    import numba

    return int(numba.get_num_threads())
