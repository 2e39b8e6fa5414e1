"""model/kernel_runtime.load_numba_targets: numba started without scipy.linalg and coverage, the
cached kernels still run and give the same numbers, and both imports work again afterwards;
release_compiler_pages: LLVM's pages leave the resident set and a kernel run afterwards (also one
compiled anew, which runs LLVM again) gives the same numbers.

In a fresh interpreter (this test process has imported numba and scipy already), with the
package imported from the same place as here."""
from __future__ import annotations

import functools
import json
import subprocess
import sys

from rover_stability.model.kernel_runtime import COMPILER_LIBRARY, _clean_mappings
from rover_stability.ros.node_process import module_env

_SCRIPT = r"""
import json, sys
from rover_stability.model import kernel_runtime
from rover_stability.model.kernel_cache import warm_input
from rover_stability.model.rover_model import RoverModel
from rover_stability.model.rover_parameters import load_params

started = kernel_runtime.load_numba_targets()
again = kernel_runtime.load_numba_targets()
model = RoverModel(load_params(), "physical")
out = model.step(warm_input(1).sample(0))
loaded = {name: name in sys.modules for name in ("scipy.linalg", "coverage", "numba.np.arraymath")}
hidden_left = [n for n in kernel_runtime.HIDDEN_IMPORTS if n in sys.modules and sys.modules[n] is None]
import scipy.linalg  # importable again

def resident_mb():
    # the test's own count (not the code under test's filter): the resident and the anonymous
    # (private, copied-on-write) MB of every mapping of the LLVM library, writable or not
    rss = anonymous = 0
    mine = False
    for line in open("/proc/self/smaps"):
        head = line.split()
        if head and not head[0].endswith(":"):                  # a mapping's line: range perms ... path
            mine = len(head) >= 6 and head[5].rsplit("/", 1)[-1].startswith("libllvmlite")
        elif mine and head[0] == "Rss:":
            rss += int(head[1])
        elif mine and head[0] == "Anonymous:":
            anonymous += int(head[1])
    return rss / 1024, anonymous / 1024

before, _ = resident_mb()
released = kernel_runtime.release_compiler_pages()
after, anonymous_after = resident_mb()
again_out = model.step(warm_input(1).sample(0))
import numba, numpy as np
fresh = numba.njit(lambda x: np.sqrt(x) + 1.0)(4.0)      # a new compile: LLVM runs from its released pages
print(json.dumps({"started": started, "again": again, "backend": model.backend, "loaded": loaded,
                  "hidden_left": hidden_left, "margin": out.margin_min.tolist(),
                  "llvm_mb_before": before, "released_mb": released, "llvm_mb_after": after,
                  "llvm_anonymous_mb_after": anonymous_after,
                  "margin_after_release": again_out.margin_min.tolist(), "fresh": fresh}))
"""


def _run(script: str) -> dict:
    done = subprocess.run([sys.executable, "-P", "-c", script], env=module_env(), capture_output=True,
                          text=True, timeout=120, check=False)
    assert done.returncode == 0, done.stderr[-2000:]
    return json.loads(done.stdout.strip().splitlines()[-1])


@functools.cache
def _lean() -> dict:
    """The script's figures (one fresh interpreter for the tests that read them)."""
    return _run(_SCRIPT)


def test_numba_starts_without_scipy_linalg_and_the_kernel_gives_the_same_margin() -> None:
    lean = _lean()
    assert lean["started"] is True and lean["again"] is False
    assert lean["backend"] == "numba"
    assert lean["loaded"] == {"scipy.linalg": False, "coverage": False, "numba.np.arraymath": True}
    assert lean["hidden_left"] == []
    # the same step in a process that started numba the ordinary way (scipy.linalg loaded)
    plain = _run(_SCRIPT.replace("started = kernel_runtime.load_numba_targets()",
                                 "import scipy.linalg, numba.np.arraymath; started = True"))
    assert plain["loaded"]["scipy.linalg"] is True
    assert lean["margin"] == plain["margin"]


def test_compiler_pages_are_released_and_the_kernels_still_give_the_same_margin() -> None:
    lean = _lean()
    # the library's whole resident set, counted by the test: starting numba and loading a kernel
    # touched LLVM; the release takes what it reports out of it, and leaves little but the
    # library's private (relocated, written) pages, which madvise cannot give back
    assert lean["released_mb"] > 20.0
    assert abs((lean["llvm_mb_before"] - lean["llvm_mb_after"]) - lean["released_mb"]) < 1.0
    assert lean["llvm_mb_after"] < lean["llvm_anonymous_mb_after"] + 2.0
    assert lean["margin_after_release"] == lean["margin"]
    assert lean["fresh"] == 3.0


_SMAPS = """\
7f0000000000-7f0000004000 r--p 00000000 08:01 11 /venv/llvmlite/binding/libllvmlite.so
Rss:                  16 kB
Anonymous:             0 kB
7f0000004000-7f0000010000 r-xp 00004000 08:01 11 /venv/llvmlite/binding/libllvmlite.so
Rss:                  48 kB
Anonymous:             0 kB
7f0000010000-7f0000012000 r--p 00010000 08:01 11 /venv/llvmlite/binding/libllvmlite.so
Rss:                   8 kB
Anonymous:             8 kB
7f0000012000-7f0000013000 rw-p 00012000 08:01 11 /venv/llvmlite/binding/libllvmlite.so
Rss:                   4 kB
Anonymous:             0 kB
7f0000013000-7f0000014000 r-xp 00000000 08:01 12 /usr/lib/libc.so.6
Rss:                   4 kB
Anonymous:             0 kB
7f0000014000-7f0000015000 r-xp 00000000 00:00 0
Rss:                   4 kB
Anonymous:             0 kB
7f0000015000-7f0000016000 r--p 00000000 08:01 11 /venv/llvmlite/binding/libllvmlite.so
Rss:                   0 kB
Anonymous:             0 kB
"""


def test_only_the_clean_unwritable_resident_mappings_of_the_library_are_chosen() -> None:
    # written (relocated) pages, writable mappings, other files and anonymous memory are kept
    assert _clean_mappings(_SMAPS, COMPILER_LIBRARY) == [
        (0x7f0000000000, 0x7f0000004000, 16 * 1024), (0x7f0000004000, 0x7f0000010000, 48 * 1024)]
