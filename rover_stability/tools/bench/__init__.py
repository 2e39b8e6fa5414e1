"""``rover-stability bench [--short] [--fleet] [--json FILE]``: how fast the model, the offline
evaluation and the node are.

Modules, one per part: :mod:`~rover_stability.tools.bench.model_figures` (step, batch,
backends, reference recursion vs fast path, Pinocchio), :mod:`~rover_stability.tools.bench.
evaluate_figures` (evaluate on one bag, ``--fleet``), :mod:`~rover_stability.tools.bench.
node_figures` (stability_monitor over DDS; the only one that imports rclpy),
:mod:`~rover_stability.tools.bench.machine` (the machine facts),
:mod:`~rover_stability.tools.bench.options` (BenchOptions, BenchError) and
:mod:`~rover_stability.tools.bench.runner` (the run, the table, the JSON).

Figures (JSON keys; the table prints them with their targets):

* ``step_us_p50``, ``step_us_p99``, ``step_us_mean``: one ``RoverModel.step`` (validation,
  attitude, four-leg kinematics and Newton-Euler recursion, normal forces, critical moments,
  margins, outputs) timed call by call over ``step_cycles`` (>= 20 000; --short: ~2 000, every
  third) samples of every thesis scenario (scenarios.list_scenarios(), generated at
  ``step_rate_hz``), physical convention,
  attitude and rates given (the node's default: attitude from the IMU). ``step_kinematic_us_p50``:
  the same with the kinematic attitude (joints + terrain: the rest pose) on a subset (issue 19:
  at most 2x ``step_us_p50`` in the same run).
  ``machine.model_backend``: the backend that ran (numba unless ROVER_STABILITY_FASTPATH=0).
* ``batch_samples_per_s``: ``RoverModel.evaluate`` over every thesis scenario at 100 Hz
  (--short: 10 Hz; ``batch_samples`` samples in all; generating the inputs is not timed); ``batch_threads``:
  numba's threads for it.
* Same-run references for the backends (model.py, kernel.py): ``step_numpy_us_p50/p99`` (the
  numpy path's step on every ``numpy_step_every``-th step sample), ``step_numpy_over_step``
  (p50 ratio), ``batch_one_thread_samples_per_s`` (evaluate with numba on one thread),
  ``batch_numpy_samples_per_s`` (the numpy path's evaluate; --short: on every third scenario)
  and ``batch_over_numpy``.
* Reference recursion vs fast path, on ``reference_samples`` (2 000; --short: 40) of the step
  samples (contact forces: the model's normal forces): ``reference_us_per_sample`` (dynamics_reference.
  reference_step, the plain link-by-link Python loop), ``fastpath_us_per_sample`` (leg_frames,
  forward_recursion, link_loads, universal_wrench, joint_torques for one sample),
  ``fastpath_batch_us_per_sample`` (the same for all these samples at once) and the ratios;
  ``reference_over_step``: reference_us_per_sample / step_us_p50 (the whole compiled step,
  contact and margins included, against the reference's recursion alone).
  The benchmark asserts that both give the same joint torques and universal wrench: to 1e-12
  absolute on 200 (--short: 40) random states with moderate rates (as test_model_api does), and on the scenario
  samples to 1e-12 relative to the wheels' centripetal load m4 qd4^2 a4 (the thesis scenarios
  spin the wheels at up to 20 000 rad/s: then both implementations carry rounding noise of that
  load times 1e-16, about 1e-9 N, in terms that cancel).
* ``pinocchio_rnea_us`` and ``fastpath_over_pinocchio``: Pinocchio's compiled ``pin.rnea`` on
  the equivalent floating-base model (pinocchio_model.benchmark_inputs), the compiled floor.
* Engine (:mod:`~rover_stability.tools.bench.engine_figures`, in this process, no DDS): the
  node's one computation between decode and encode, ``PipelineEngine.run`` on one time step's
  decoded imu, terrain and joint state (the output columns of the cycle), timed call by call over
  ``engine_cycles`` steps (1 000; --short: 60) of the node figures' scenario at 500 Hz, the node's
  default parameters: ``engine_cycle_us_p50`` with ``acceleration_envelope`` on (every stage),
  ``engine_cycle_kinematic_us_p50`` the same with ``attitude_source: kinematic``,
  ``engine_cycle_no_envelope_us_p50`` with the envelope off, ``envelope_cost_ratio`` = (on - off)
  / off (p50s of the same run).
* Node (``stability_monitor`` started as a child process with its params file, over real DDS
  on localhost, its own ROS_DOMAIN_ID): this process publishes /joint_states, /imu/data and
  /terrain (a thesis scenario sampled at the input rate, looped, stamps 1/rate apart) and
  receives /stability/margin and /diagnostics.
  ``node_max_rate_hz``: the highest joint-state rate (imu and terrain at the same rate) with zero
  dropped cycles (every joint state answered by a margin with its stamp, none UNKNOWN) over a
  window of ``node_rate_window_s`` s (30 s; --short: 0.5 s), searched by doubling from 125 Hz
  then bisecting (--short: 250, 500, 1 000, 2 000, 4 000 Hz until a rate drops a cycle; no
  bisection).
  ``node_latency_ms_p50/p99``: at 500 Hz, end to end from this process's send time of a joint
  state to its receive time of the margin with the same stamp (both clocks in this process);
  ``node_compute_ms_mean/max``: the node's own compute time per cycle (its /diagnostics: the
  pipeline's cycle, model step included). ``node_cpu_ms_per_cycle``: the node process's CPU
  time (/proc/<pid>/stat) per cycle at node_max_rate_hz (everything: executor, conversions,
  pipeline, publishing); ``bench_cpu_ms_per_cycle``: this process's.
  ``node_latency_at_max_rate_ms_p50/p99``: the same at node_max_rate_hz.
  ``node_rss_mb``: the node's VmRSS (/proc/<pid>/status) after ``node_rss_duration_s`` s at 500 Hz
  (600 s on a fresh node; --short: 1.5 s on the rate search's node); ``node_rss_growth_mb``: its
  growth over that run (from the end of a warm-up); ``node_pss_mb`` and ``node_uss_mb`` at the
  same time from /proc/<pid>/smaps_rollup (PSS: Pss, shared pages divided among their users;
  USS: Private_Clean + Private_Dirty + Private_Hugetlb, what ending the node frees).
  ``node_dropped_at_500hz``: cycles without a margin in that run.
* Offline evaluation (evaluate_* keys, same run, one bag) and with ``--fleet`` the fleet
  scaling (fleet_* keys): see :mod:`rover_stability.tools.bench.evaluate_figures`.
* ``machine``: CPU model, cores, load averages, Python/numpy versions, numpy's SIMD, the
  OPENBLAS_* / *_NUM_THREADS environment.

``--short`` is CI's smoke run: every figure is produced (~15 s on the project's 2-core machine),
none is precise. It cuts the sample counts above (model_figures.SHORT, engine_figures.SHORT,
node_figures.SHORT: 0.5 s probes upward from 250 Hz after a handshake, a 1.5 s memory run on the
same node),
evaluates the first 30 s of case04_test3's scenario (a bag generated on the fly) once per figure
after one warm-up (evaluate_figures), and starts the node while the model figures run. The
correctness checks (reference recursion == fast path on scenario and random states) run in
both modes. What it cannot cut: starting the node (~3.5 s at load 5 until it answers: Python,
numba and rclpy imports, DDS discovery, its kernels loaded on the first cycle; hence the early
start) and stopping it cleanly (~1.2 s). The full run is unchanged.
"""
from rover_stability.tools.bench.options import BenchError, BenchOptions
from rover_stability.tools.bench.runner import NUMERIC_KEYS, TARGETS, run, table

__all__ = ["NUMERIC_KEYS", "TARGETS", "BenchError", "BenchOptions", "run", "table"]
