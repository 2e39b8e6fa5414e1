"""model/kernel_runtime.load_numba_targets: numba started without scipy.linalg and coverage, the
cached kernels still run and give the same numbers, and both imports work again afterwards.

In a fresh interpreter (this test process has imported numba and scipy already), with the
package imported from the same place as here."""
from __future__ import annotations

import json
import subprocess
import sys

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
print(json.dumps({"started": started, "again": again, "backend": model.backend, "loaded": loaded,
                  "hidden_left": hidden_left, "margin": out.margin_min.tolist()}))
"""


def _run(script: str) -> dict:
    done = subprocess.run([sys.executable, "-P", "-c", script], env=module_env(), capture_output=True,
                          text=True, timeout=120, check=False)
    assert done.returncode == 0, done.stderr[-2000:]
    return json.loads(done.stdout.strip().splitlines()[-1])


def test_numba_starts_without_scipy_linalg_and_the_kernel_gives_the_same_margin() -> None:
    lean = _run(_SCRIPT)
    assert lean["started"] is True and lean["again"] is False
    assert lean["backend"] == "numba"
    assert lean["loaded"] == {"scipy.linalg": False, "coverage": False, "numba.np.arraymath": True}
    assert lean["hidden_left"] == []
    # the same step in a process that started numba the ordinary way (scipy.linalg loaded)
    plain = _run(_SCRIPT.replace("started = kernel_runtime.load_numba_targets()",
                                 "import scipy.linalg, numba.np.arraymath; started = True"))
    assert plain["loaded"]["scipy.linalg"] is True
    assert lean["margin"] == plain["margin"]
