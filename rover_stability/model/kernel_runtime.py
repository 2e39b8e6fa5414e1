"""numba's process-wide start for a process that only loads cached kernels (the node).

numba initialises its CPU target (the typing and lowering registries) on the first kernel call.
Two of the modules it imports then cost memory and serve no cached kernel:

* ``scipy.linalg`` (~17 MB resident): ``numba.np.arraymath`` asks at import whether a BLAS exists
  (``_HAVE_BLAS``, which only chooses how ``np.correlate``/``np.convolve`` are *compiled*); no
  kernel of this package calls BLAS or LAPACK, and a kernel that did would import
  scipy.linalg itself when first called (numba's helper library loads the functions lazily).
* ``coverage`` (~4 MB, with sqlite3): ``numba.misc.coverage_support`` imports it when it is
  installed (a test dependency), to report lines of compiled code to a running coverage
  measurement; when one runs, coverage is imported already and nothing is hidden.

:func:`load_numba_targets` imports numba and initialises its CPU target with those two imports
hidden (``sys.modules[name] = None`` for the duration; each only when not imported already), then
unhides them. The node calls it before it builds its model (``model_backend`` numba or auto).

:func:`kernel_array`: an argument as a compiled kernel takes it (C-contiguous, one dtype), without
a conversion when it is one already (the per-cycle wrappers' arguments usually are).
"""
from __future__ import annotations

import sys
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

import numpy as np

#: Imports hidden while numba starts (see the module docstring).
HIDDEN_IMPORTS: tuple[str, ...] = ("scipy.linalg", "coverage")


def kernel_array(a: Any, dtype: np.dtype[Any]) -> np.ndarray:
    """`a` as a C-contiguous array of `dtype` (an np.dtype instance): `a` itself when it is one
    (no np.ascontiguousarray call, ~0.5 us each in a one-cycle wrapper), else converted."""
    if type(a) is np.ndarray and a.dtype is dtype and a.flags.c_contiguous:
        return a
    return np.ascontiguousarray(a, dtype=dtype)


@contextmanager
def _hidden(names: tuple[str, ...]) -> Iterator[tuple[str, ...]]:
    """`names` not importable inside the block (those not imported yet); yields the hidden ones."""
    hidden = tuple(n for n in names if n not in sys.modules)
    for name in hidden:
        sys.modules[name] = None  # type: ignore[assignment]  # the import system's "not importable"
    try:
        yield hidden
    finally:
        for name in hidden:
            if name in sys.modules and sys.modules[name] is None:
                del sys.modules[name]


def load_numba_targets() -> bool:
    """Import numba and initialise its CPU target without scipy.linalg and coverage (module
    docstring). False when numba is not installed (the numpy path serves) or was started
    already (nothing to save any more); True when this call started it."""
    if "numba.np.arraymath" in sys.modules:
        return False
    with _hidden(HIDDEN_IMPORTS):
        try:
            from numba.core.registry import cpu_target
        except ImportError:
            return False
        cpu_target.target_context.refresh()
        cpu_target.typing_context.refresh()
    return True
