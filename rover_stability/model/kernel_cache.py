"""Compile the model's numba kernels into their on-disk cache: ``python -m rover_stability.model.kernel_cache``.

numba compiles `RoverModel`'s kernels (kernel.py, and the kinematic attitude's in
rest_pose_kernel.py) on their first call and caches the machine
code in the package's ``__pycache__`` (one cache per installed copy of the package). A cold
compile takes tens of seconds; with the cache warm, a new process loads the kernels in a fraction
of a second. `make setup` runs this module after installing the package, so no node, test or
tool compiles on its first cycle.

numba checks a cached kernel against its own source file only, not against the constants it
takes from other modules (contact.py, dynamics.py, ...). ``--fresh`` therefore first removes the
package's cached kernels (``__pycache__/kernel.*.nbi|nbc`` and ``rest_pose_kernel.*.nbi|nbc``,
and those of the later layers' compiled modules, e.g. the peer criteria's
``criteria/__pycache__/criteria_kernel.*``); `make setup` warms with it after every reinstall.

Runs one sample (``step``) and one batch (``evaluate``, above the threshold of the parallel
kernel; then the acceleration envelope's kernel, envelope_kernel.py, and the model stage's lifted
wheels, output_kernel.lifted_rows; then the compiled stages above the model: the input stage's,
the peer criteria's, the level policy's and the time to tip's, and the known cycles' one call,
pipeline/known_kernel.py, `warm_elsewhere`) of Conf_0 at rest
(:func:`warm_input`: no scenario needed) in both dynamics conventions, with the attitude given
and with the kinematic attitude, then each later layer's module's ``warm()``. Prints where the
package lives, the backend and the time taken; exit code 0, or 1 when the numba backend is not
available (the numpy path then serves).
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib
import sys
import time
from pathlib import Path

import numpy as np

from rover_stability.model.rover_model import ModelInput, RoverModel
from rover_stability.model.rover_parameters import RoverParams, load_params

#: Samples of the warm-up batch: enough for the parallel kernel (kernel.PARALLEL_MIN_SAMPLES).
WARM_SAMPLES = 1024
#: The modules of the model whose numba code is cached (kernel.py, rest_pose_kernel.py, envelope_kernel.py,
#: output_kernel.py: `step` and `evaluate` compile it).
_COMPILED_MODULES = ("kernel", "rest_pose_kernel", "envelope_kernel", "output_kernel")
#: Compiled modules of the layers above the model, as (layer folder, module): their cached files
#: (remove_cached_kernels), and the modules whose ``warm()`` compiles them, imported by name (this
#: module may not import those layers: docs/ARCHITECTURE.md).
_COMPILED_ELSEWHERE = (("criteria", "criteria_kernel"), ("criteria", "time_to_tip_kernel"),
                       ("pipeline", "level_policy_kernel"), ("pipeline", "input_kernel"), ("pipeline", "known_kernel"))
_WARM_UPS = ("rover_stability.criteria.criteria_kernel", "rover_stability.pipeline.level_policy",
             "rover_stability.pipeline.input_kernel", "rover_stability.pipeline.known_cycles")
#: Conf_0's shoulders (rad), physical order RF, RR, LF, LR.
CONF0_SHOULDERS = np.radians([45.0, -45.0, -45.0, 45.0])


def warm_input(n: int = WARM_SAMPLES) -> ModelInput:
    """n samples of Conf_0 on flat ground with the attitude given, accelerating forward from 0
    to 2 m/s^2 (the kernel compiles for the argument types, whatever the values)."""
    q = np.zeros((n, 12))
    q[:, 4:8] = CONF0_SHOULDERS
    z4, z3 = np.zeros((n, 4)), np.zeros((n, 3))
    a = np.zeros((n, 3))
    a[:, 0] = np.linspace(0.0, 2.0, n)
    return ModelInput(joint_position=q, joint_velocity=np.zeros((n, 12)), joint_acceleration=np.zeros((n, 12)),
                      ground_height=z4, slope_longitudinal=z4, slope_lateral=z4,
                      contact_hint=np.zeros((n, 4), np.uint8), attitude=z3, angular_velocity=z3,
                      angular_acceleration=z3, linear_acceleration=a)


#: warm's parts: every kernel; the model's parallel kernel alone; every kernel but that one.
PARTS = ("all", "parallel", "serial")


def warm(params: RoverParams | None = None, *, part: str = "all") -> tuple[str, float]:
    """Run every kernel once (one step and one batch, attitude given and kinematic, both
    conventions); returns (backend, seconds). part (PARTS): "parallel" compiles only the model's
    parallel kernel (kernel.evaluate_rows_parallel, ~30 % of the compile), "serial" every other
    kernel (its batches below kernel.PARALLEL_MIN_SAMPLES): `main --jobs 2` runs the two side by
    side, so make setup's compile takes the second core where the message build leaves it idle."""
    from rover_stability.model.kernel import PARALLEL_MIN_SAMPLES, evaluate_rows_parallel

    if part not in PARTS:
        raise ValueError(f"part must be one of {PARTS}, got {part!r}")
    params = load_params() if params is None else params
    series = warm_input() if part == "all" else warm_input(PARALLEL_MIN_SAMPLES // 2)
    without_attitude = dataclasses.replace(series, attitude=None)
    t0 = time.perf_counter()
    backend = ""
    if part == "parallel":
        model = RoverModel(params, "physical")
        arguments = model.kernel_arguments(warm_input())
        if arguments is not None:                    # the numba backend
            evaluate_rows_parallel(*arguments)
        return model.backend, time.perf_counter() - t0
    for convention in ("physical", "thesis"):
        model = RoverModel(params, convention)
        backend = model.backend
        for inp in (series, without_attitude):
            model.step(inp.sample(0))
            model.evaluate(inp)
        if backend == "numba" and convention == "physical":
            warm_envelope(model, series)
            warm_lifted(model, series)
    warm_elsewhere()
    return backend, time.perf_counter() - t0


def warm_elsewhere() -> None:
    """Compile (or load) the kernels of the layers above the model (_WARM_UPS' ``warm()``)."""
    for name in _WARM_UPS:
        importlib.import_module(name).warm()


def warm_lifted(model: RoverModel, series: ModelInput) -> None:
    """Compile (or load) the model stage's lifted wheels (output_kernel.lifted_rows; `step` and
    `evaluate` compile the rest of output_kernel.py)."""
    from rover_stability.model.output_kernel import lifted_rows

    out = model.step(series.sample(0))
    lifted_rows(out.contact_points, series.ground_height[:1], 0.01, np.empty((1, 4), dtype=bool))


def warm_envelope(model: RoverModel, series: ModelInput) -> None:
    """Compile (or load) the acceleration envelope's kernel (envelope_kernel.py) for its argument
    types, with the platform acceleration given and from the wheels."""
    from rover_stability.model.envelope_kernel import envelope_rows

    out = model.evaluate(series)
    for la in (series.linear_acceleration, None):
        envelope_rows(out.contact_points, out.surface_normals, out.applied_force, out.applied_moment,
                      out.centre_of_mass, out.edge_margin_per_weight, out.support, out.attitude,
                      np.zeros((1, 3)) if la is None else np.ascontiguousarray(la), np.zeros(len(out)),
                      la is not None, float(out.weight), -model.params.total_mass, 0.02, 30.0, 1e-12,
                      np.empty((len(out), 9)), np.empty((len(out), 5), np.int64))


def warm_step(model: RoverModel) -> float:
    """One `model.step` on a sample at rest (attitude given), so that the kernel (and the
    envelope's, and the compiled modules outside model/ whatever the backend) is loaded (or
    compiled) before the first real cycle; returns the seconds it took. The node calls it while
    it configures."""
    sample = warm_input(1)
    t0 = time.perf_counter()
    # first and whatever the model's backend (or a rover the warm-up sample does not fit): the
    # input stage, the criteria and the level policy are compiled for every backend, and loading
    # them and numba itself on the first message would stall the node for ~0.5 s
    warm_elsewhere()
    model.step(sample)
    if model.backend == "numba" and model.convention == "physical":
        warm_envelope(model, sample)
        warm_lifted(model, sample)
    return time.perf_counter() - t0


def remove_cached_kernels() -> list[Path]:
    """Delete this copy of the package's cached numba kernels; returns the files removed."""
    here = Path(__file__).resolve().parent
    places = [(here, module) for module in _COMPILED_MODULES] + [
        (here.parent / layer, module) for layer, module in _COMPILED_ELSEWHERE]
    removed = [path for folder, module in places for ext in ("nbi", "nbc")
               for path in sorted((folder / "__pycache__").glob(f"{module}.*.{ext}"))]
    for path in removed:
        path.unlink(missing_ok=True)
    return removed


def main(argv: list[str] | None = None) -> int:
    import subprocess

    import rover_stability

    parser = argparse.ArgumentParser(
        prog="python -m rover_stability.model.kernel_cache", description=__doc__.splitlines()[0]
    )
    parser.add_argument("--fresh", action="store_true", help="remove the cached kernels first (compile anew)")
    parser.add_argument("--jobs", type=int, choices=(1, 2), default=1,
                        help="2: the model's parallel kernel compiled in a second process beside the rest")
    parser.add_argument("--part", choices=PARTS, default="all", help=argparse.SUPPRESS)   # --jobs 2's processes
    args = parser.parse_args(argv)
    start = time.perf_counter()
    removed = remove_cached_kernels() if args.fresh else []
    second = None
    part = args.part
    if args.jobs == 2 and part == "all":
        second = subprocess.Popen([sys.executable, "-m", "rover_stability.model.kernel_cache", "--part", "parallel"])
        part = "serial"
    backend, _seconds = warm(part=part)
    if second is not None and second.wait() != 0:
        print(f"rover_stability.model.kernel_cache: the parallel kernel's process failed ({second.returncode})",
              file=sys.stderr)
        return 1
    fresh = f" (fresh: {len(removed)} cached files removed)" if args.fresh else ""
    jobs = " in two processes" if second is not None else ""
    seconds = time.perf_counter() - start
    print(f"rover_stability.model.kernel_cache: {rover_stability.__file__}: backend {backend}, {seconds:.1f} s"
          f"{jobs}{fresh}")
    return 0 if backend == "numba" else 1


if __name__ == "__main__":
    sys.exit(main())
