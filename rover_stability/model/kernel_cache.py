"""Compile the model's numba kernels into their on-disk cache: ``python -m rover_stability.model.kernel_cache``.

numba compiles `RoverModel`'s kernels (kernel.py) on their first call and caches the machine
code in the package's ``__pycache__`` (one cache per installed copy of the package). A cold
compile takes tens of seconds; with the cache warm, a new process loads the kernels in a fraction
of a second. `make setup` runs this module after installing the package (and `make test` for the
source tree the tests import), so no node, test or tool compiles on its first cycle.

numba checks a cached kernel against its own source file only, not against the constants it
takes from other modules (contact.py, dynamics.py, ...). ``--fresh`` therefore first removes the
package's cached kernels (``__pycache__/kernel.*.nbi|nbc``); `make setup` warms with it after
every reinstall, `make test` whenever the package's sources changed (a content-keyed stamp).

Runs one sample (``step``) and one batch (``evaluate``, above any threshold for a parallel
kernel) of a thesis scenario in both dynamics conventions, with the attitude given and with
the kinematic attitude. Prints where the package lives, the backend and the time taken; exit
code 0, or 1 when the numba backend is not available (the numpy path then serves).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from rover_stability.model.rover_model import ModelInput, RoverModel
from rover_stability.model.rover_parameters import RoverParams, load_params
from rover_stability.scenarios.thesis_scenarios import generate, get_scenario

#: A scenario with contact changes (case 4, test 3: Example 1) and the rate of the batch.
WARM_CASE: tuple[int, int] = (4, 3)
WARM_RATE_HZ: float = 100.0


def warm(params: RoverParams | None = None) -> tuple[str, float]:
    """Run every kernel once; returns (backend, seconds)."""
    params = load_params() if params is None else params
    series = generate(get_scenario(*WARM_CASE), params, WARM_RATE_HZ).model_input()
    without_attitude = _without_attitude(series)
    t0 = time.perf_counter()
    backend = ""
    for convention in ("physical", "thesis"):
        model = RoverModel(params, convention)
        backend = model.backend
        for inp in (series, without_attitude):
            model.step(inp.sample(0))
            model.evaluate(inp)
    return backend, time.perf_counter() - t0


def warm_step(model: RoverModel) -> float:
    """One `model.step` on a sample at rest (the first of the warm scenario at 1 Hz, attitude
    given), so that the kernel is loaded (or compiled) before the first real cycle; returns
    the seconds it took. The node calls it while it configures."""
    sample = generate(get_scenario(*WARM_CASE), model.params, 1.0).model_input().sample(0)
    t0 = time.perf_counter()
    model.step(sample)
    return time.perf_counter() - t0


def remove_cached_kernels() -> list[Path]:
    """Delete this copy of the package's cached numba kernels; returns the files removed."""
    cache = Path(__file__).resolve().parent / "__pycache__"
    removed = sorted(cache.glob("kernel.*.nbi")) + sorted(cache.glob("kernel.*.nbc"))
    for path in removed:
        path.unlink(missing_ok=True)
    return removed


def _without_attitude(inp: ModelInput) -> ModelInput:
    import dataclasses

    return dataclasses.replace(inp, attitude=None)


def main(argv: list[str] | None = None) -> int:
    import rover_stability

    parser = argparse.ArgumentParser(
        prog="python -m rover_stability.model.kernel_cache", description=__doc__.splitlines()[0]
    )
    parser.add_argument("--fresh", action="store_true", help="remove the cached kernels first (compile anew)")
    args = parser.parse_args(argv)
    removed = remove_cached_kernels() if args.fresh else []
    backend, seconds = warm()
    fresh = f" (fresh: {len(removed)} cached files removed)" if args.fresh else ""
    print(f"rover_stability.model.kernel_cache: {rover_stability.__file__}: backend {backend}, {seconds:.1f} s{fresh}")
    return 0 if backend == "numba" else 1


if __name__ == "__main__":
    sys.exit(main())
