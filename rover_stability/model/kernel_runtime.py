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

Once the kernels are loaded, numba's LLVM (``libllvmlite.so``, ~180 MB on disk) is not run again:
a cycle calls machine code in anonymous memory through numba's dispatcher (its own C extension).
Yet starting the CPU target and loading the cached kernels touch ~50-60 MB of LLVM's code and
read-only data, which stay in the node's resident set (VmRSS, and USS as no other process maps
them) for the life of the process. :func:`release_compiler_pages` gives them back to the page
cache (``madvise(MADV_DONTNEED)``): only mappings of that library that cannot be written and hold
no private copy of a page (``Anonymous: 0 kB`` in /proc/self/smaps), so every page is the file's
and a later use (a new engine after a parameter change, a kernel compiled anew) reads it back
from the page cache (a minor fault), unchanged.

:func:`kernel_array`: an argument as a compiled kernel takes it (C-contiguous, writable, one
dtype: the one signature make setup compiles; a read-only or strided array would compile
another, seconds, at run time), without a conversion when it is one already (the per-cycle
wrappers' arguments usually are).
"""
from __future__ import annotations

import ctypes
import ctypes.util
import re
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

#: Imports hidden while numba starts (see the module docstring).
HIDDEN_IMPORTS: tuple[str, ...] = ("scipy.linalg", "coverage")
#: The shared library whose clean pages release_compiler_pages gives back (llvmlite's LLVM).
COMPILER_LIBRARY = "libllvmlite.so"
#: madvise's advice "not needed now" (Linux <sys/mman.h>): a file page is read again on next use.
_MADV_DONTNEED = 4
#: A mapping's line in /proc/PID/smaps: "start-end perms offset dev inode [path]".
_MAPPING = re.compile(r"^([0-9a-f]+)-([0-9a-f]+) (\S{4}) \S+ \S+ \S+\s*(.*)$")


def kernel_array(a: Any, dtype: np.dtype[Any]) -> np.ndarray:
    """`a` as a C-contiguous array of `dtype` (an np.dtype instance): `a` itself when it is one
    (no np.ascontiguousarray call, ~0.5 us each in a one-cycle wrapper), else converted."""
    if type(a) is np.ndarray and a.dtype is dtype and a.flags.c_contiguous and a.flags.writeable:
        return a
    return np.array(a, dtype=dtype, order="C")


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


def _clean_mappings(smaps: str, library: str) -> list[tuple[int, int, int]]:
    """(start, end, resident bytes) of each mapping of `library` in the text of /proc/PID/smaps
    that is not writable and holds no private (anonymous, copied-on-write) page."""
    out: list[tuple[int, int, int]] = []
    current: list[int] | None = None          # start, end, Rss, Anonymous (bytes)

    def close() -> None:
        if current is not None and current[3] == 0 and current[2] > 0:
            out.append((current[0], current[1], current[2]))

    for line in smaps.splitlines():
        m = _MAPPING.match(line)
        if m is not None:
            close()
            start, end, perms, path = m.groups()
            ok = "w" not in perms and Path(path).name.startswith(library)
            current = [int(start, 16), int(end, 16), 0, 0] if ok else None
        elif current is not None and line.startswith(("Rss:", "Anonymous:")):
            current[2 if line.startswith("Rss:") else 3] = int(line.split()[1]) * 1024
    close()
    return out


def release_compiler_pages(library: str = COMPILER_LIBRARY) -> float:
    """Give the clean pages of numba's LLVM library back to the page cache (module docstring);
    returns the resident MB they held (0.0 where /proc/self/smaps or madvise is missing)."""
    try:
        smaps = Path("/proc/self/smaps").read_text()
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
    except OSError:
        return 0.0
    released = 0
    for start, end, resident in _clean_mappings(smaps, library):
        if libc.madvise(ctypes.c_void_p(start), ctypes.c_size_t(end - start), _MADV_DONTNEED) == 0:
            released += resident
    return released / 2**20
