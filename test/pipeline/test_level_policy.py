"""The compiled level policy (pipeline.level_policy.decide, its kernel level_policy_kernel) against
its plain oracle (pipeline/reference/level_policy.py: margins.LevelMonitor and the reference
time-to-tip fit), one cycle at a time and k at once, and the compiled time to tip
(criteria.TimeToTip, time_to_tip_kernel) against criteria/reference/time_to_tip.py.

Tolerance 0 everywhere: the kernels accumulate the same sums in the same order and solve the same
closed forms as the oracles (no reassociation: numba without fastmath), so equal bits are
expected, and k at once equals one at a time by construction of the carried state."""
from __future__ import annotations

import dataclasses
import math
from types import SimpleNamespace

import numpy as np
import pytest
from model_helpers import params as params_rover
from model_helpers import run

from rover_stability.criteria import peer_criteria as crit
from rover_stability.criteria.reference import time_to_tip as ref_ttt
from rover_stability.model.margins import ALARM, OK, UNKNOWN, WARN, Level, LevelConfig, LevelMonitor
from rover_stability.pipeline import level_policy as lp
from rover_stability.pipeline import level_policy_kernel as lpk
from rover_stability.pipeline.config import Criterion, PipelineConfig
from rover_stability.pipeline.reference import level_policy as ref


def _same(a: np.ndarray, b: np.ndarray) -> bool:
    """Equal bits (NaN where NaN)."""
    a, b = np.asarray(a), np.asarray(b)
    return a.shape == b.shape and bool(np.all((a == b) | (np.isnan(a.astype(float)) & np.isnan(b.astype(float)))))


def _scripted(value: np.ndarray, *, convention: str = "physical", tipping: np.ndarray | None = None,
              support_count: np.ndarray | None = None) -> tuple[SimpleNamespace, SimpleNamespace]:
    """Model outputs and peer criteria carrying a scripted driving value (k,): the thesis
    margin per weight (weight 1), and the dynamic margin on edge 2 (the others 1 m above)."""
    k = value.shape[0]
    peer = np.repeat(value[:, None], 4, axis=1) + np.array([1.0, 1.0, 0.0, 1.0])
    out = SimpleNamespace(
        margin_min_per_weight=value.astype(float), margin_min=value.astype(float), weight=1.0,
        min_edge=np.full(k, 1, np.uint8), margin_min_edge=np.full(k, 2, np.uint8),
        tipping=np.zeros(k, bool) if tipping is None else tipping,
        support_count=np.full(k, 4, np.uint8) if support_count is None else support_count,
        convention=convention)
    peers = SimpleNamespace(dynamic_margin=peer, static_margin=peer + 0.5, energy_margin=peer * 0.5,
                            force_angle=peer * 2.0)
    return out, peers


def _compare(t_ns: np.ndarray, out: SimpleNamespace, peers: SimpleNamespace, restart: np.ndarray,
             config: PipelineConfig,
             split: int = 1) -> lp.PolicyResult:
    """decide over all k at once == decide in chunks of ``split`` == the oracle one at a time;
    returns the all-at-once result."""
    k = t_ns.shape[0]
    got, end = lp.decide(t_ns, out, peers, restart, lp.PolicyState(), config)
    oracle = ref.decide(t_ns, out, peers, restart, ref.initial_state(config), config)
    for name in ("level", "time_to_tip", "value", "edge", "early", "support"):
        assert _same(getattr(got, name), np.array(getattr(oracle, name))), name
    state = lp.PolicyState()
    parts = []
    for a in range(0, k, split):
        sl = slice(a, a + split)
        sub = SimpleNamespace(**{f: (v[sl] if isinstance(v, np.ndarray) else v) for f, v in vars(out).items()})
        subp = SimpleNamespace(**{f: v[sl] for f, v in vars(peers).items()})
        r, state = lp.decide(t_ns[sl], sub, subp, restart[sl], state, config)
        parts.append(r)
        assert [p.reasons(j) for p in parts[-1:] for j in range(len(p))] == [got.reasons(j) for j in range(k)[sl]]
    for name in ("level", "time_to_tip", "value", "edge", "early", "support"):
        assert _same(np.concatenate([getattr(p, name) for p in parts]), getattr(got, name)), name
    keep = [i for i in range(lpk.N_INTS) if i != lpk.HEAD]      # where the window sits in its buffer differs
    assert np.array_equal(state.ints[keep], end.ints[keep]) and _same(state.reals, end.reals)
    assert _same(state.window_t, end.window_t) and _same(state.window_value, end.window_value)
    return got


def _fields(out: object, peers: crit.CriteriaOutput) -> tuple[SimpleNamespace, SimpleNamespace]:
    """The fields of a real ModelOutput and CriteriaOutput the policy reads (rows can be sliced)."""
    names = ("margin_min_per_weight", "margin_min", "weight", "min_edge", "margin_min_edge", "tipping",
             "support_count", "convention")
    return (SimpleNamespace(**{f: getattr(out, f) for f in names}),
            SimpleNamespace(**{f: getattr(peers, f) for f in lp._PEER_FIELDS.values()}))


def test_kernel_levels_are_the_levels() -> None:
    assert [lpk._OK, lpk._WARN, lpk._ALARM, lpk._UNKNOWN] == [int(OK), int(WARN), int(ALARM), int(UNKNOWN)]
    assert {int(v) for v in Level} == {0, 1, 2, 3}


# --- scripted series crossing warn and alarm, with hysteresis and min_duration ------------------------
def _crossings(k: int = 400, seed: int = 3) -> tuple[np.ndarray, np.ndarray]:
    """Stamps at 100 Hz with a jitter and a repeated stamp now and then, and a margin per weight
    that falls through warn (0.05) and alarm (0.02), lingers in the hysteresis bands and recovers."""
    rng = np.random.default_rng(seed)
    t = np.arange(k) * 0.01
    value = 0.06 - 0.05 * np.sin(np.pi * t / t[-1]) ** 2 + rng.normal(0, 0.002, k)
    value[150:170] = 0.021 + rng.uniform(0, 0.004, 20)      # inside alarm's hysteresis band
    value[230:236] = 0.0                                      # reached
    ns = np.round(t * 1e9).astype(np.int64) + rng.integers(0, 2_000_000, k)
    ns = np.maximum.accumulate(ns)
    ns[rng.random(k) < 0.05] = 0
    ns = np.maximum.accumulate(ns)                            # repeats: the node's timer cycles
    return ns, value


@pytest.mark.parametrize("criterion", [Criterion.THESIS, Criterion.DYNAMIC_MARGIN, Criterion.FORCE_ANGLE])
@pytest.mark.parametrize("ttt_warn,order", [(0.0, 1), (1.5, 1), (2.5, 2)])
def test_scripted_crossings_equal_the_oracle(criterion: Criterion, ttt_warn: float, order: int) -> None:
    ns, value = _crossings()
    out, peers = _scripted(value)
    config = PipelineConfig(criterion=criterion, time_to_tip_warn=ttt_warn, time_to_tip_order=order,
                            time_to_tip_window=0.3,
                            levels=LevelConfig(warn=0.05, alarm=0.02, hysteresis=0.006, min_duration=0.08))
    restart = np.zeros(ns.shape[0], bool)
    got = _compare(ns, out, peers, restart, config, split=1)
    levels = set(got.level.tolist())
    assert {OK, WARN, ALARM} <= levels, levels
    assert np.isfinite(got.time_to_tip).any() and (got.time_to_tip == 0).any()
    if ttt_warn:
        assert got.early.any()


def test_hysteresis_and_min_duration_by_hand() -> None:
    """A hand-computed series: ALARM at once; ALARM held while inside alarm + h; WARN only after
    min_duration below the band; OK after min_duration above warn + h."""
    t = np.arange(15) * 0.1
    value = np.array([0.10, 0.01, 0.024, 0.03, 0.03, 0.03, 0.03, 0.06, 0.06, 0.06, 0.052, 0.06, 0.06, 0.06, 0.06])
    out, peers = _scripted(value)
    config = PipelineConfig(levels=LevelConfig(warn=0.05, alarm=0.02, hysteresis=0.005, min_duration=0.25))
    ns = np.round(t * 1e9).astype(np.int64)
    got = _compare(ns, out, peers, np.zeros(15, bool), config, split=5)
    # 0.024 <= alarm + h: stays ALARM; 0.03 from t=0.3: WARN pending since 0.3, taken at 0.6 (>= 0.25 s
    # later; 0.5 is 0.2 s); 0.06 from 0.7: OK pending since 0.7; 0.052 at 1.0 (within warn + h)
    # cancels it; 0.06 again from 1.1: OK at 1.4
    assert got.level.tolist() == [OK, ALARM, ALARM, ALARM, ALARM, ALARM, WARN, WARN, WARN, WARN, WARN, WARN, WARN,
                                  WARN, OK]


def test_a_repeated_stamp_past_the_crossing_says_now() -> None:
    """The timer cycle mode repeats a joint-state stamp (a newer IMU sample can change its
    value): it is not fed to the time to tip again and repeats the last prediction, but where its
    value has crossed (<= 0) the time to tip is 0, "now", never the time left before the crossing
    (the level says ALARM beside it); the next value above 0 repeats the last prediction again."""
    ms = 1_000_000
    ns = np.array([0, 10, 20, 30, 40, 40, 40, 40], dtype=np.int64) * ms
    value = np.array([0.10, 0.09, 0.08, 0.07, 0.06, -0.01, 0.0, 0.055])
    out, peers = _scripted(value)                # the driving value is `value` for both criteria
    for criterion in (Criterion.THESIS, Criterion.DYNAMIC_MARGIN):
        config = PipelineConfig(criterion=criterion, time_to_tip_window=1.0)
        for split in (1, 8):
            got = _compare(ns, out, peers, np.zeros(8, bool), config, split=split)
        # the five samples on the line falling 1 m/s: 0.06 m left at 0.04 s, zero 0.06 s later
        assert got.time_to_tip[4] == pytest.approx(0.06, rel=1e-9)
        assert got.time_to_tip[5] == got.time_to_tip[6] == 0.0 and got.level[5] == got.level[6] == ALARM
        assert got.time_to_tip[7] == got.time_to_tip[4]


def test_the_timer_cycle_says_now_once_a_newer_imu_sample_crosses_the_margin() -> None:
    """The per-cycle pipeline in the timer mode (StabilityPipeline.cycle at a later time, the same
    latest joint state): a newer IMU sample stamped at the joint state's stamp, with 40 m/s^2 of
    lateral specific force, turns that cycle's margin negative; the cycle repeats the joint stamp,
    so the time to tip is not fed again, and it says 0 beside the ALARM."""
    from test_time_jump import FLAT, IMU, JOINT

    from rover_stability.pipeline.stability_pipeline import StabilityPipeline

    p = StabilityPipeline(params_rover(), PipelineConfig())
    dt = 20_000_000
    t = 10 * dt
    for k in range(11):
        p.on_imu(k * dt - dt // 2, **IMU)
        p.on_terrain(k * dt, **FLAT)
        p.on_joint_state(k * dt, **JOINT)
        before = p.cycle(k * dt)
    assert before.level == OK and before.time_to_tip == math.inf and before.stamp_ns == t
    p.on_imu(t, **dict(IMU, linear_acceleration_body=[0.0, 40.0, 3.63]))
    after = p.cycle(t + dt // 2)                                  # the timer, before the next joint state
    assert after.stamp_ns == t and after.output is not None and float(after.output.margin_min[0]) < 0.0
    assert after.level == ALARM and after.time_to_tip == 0.0


def test_restarts_and_missing_support_equal_the_oracle() -> None:
    ns, value = _crossings(k=300, seed=5)
    value = value.copy()
    value[[40, 41, 120, 200]] = np.nan                        # no support polygon
    tipping = np.zeros(300, bool)
    tipping[60:65] = True
    count = np.full(300, 4, np.uint8)
    count[90:93] = 2
    out, peers = _scripted(value, tipping=tipping, support_count=count)
    peers.dynamic_margin[[40, 41, 120, 200], 1] = np.nan
    restart = np.zeros(300, bool)
    restart[[0, 77, 78, 150, 250]] = True
    ns[150:] -= 1_000_000_000                                  # a jump back in time after a restart
    for criterion in (Criterion.THESIS, Criterion.DYNAMIC_MARGIN):
        config = PipelineConfig(criterion=criterion, time_to_tip_warn=1.0, time_to_tip_window=0.25,
                                levels=LevelConfig(min_duration=0.05))
        for split in (1, 7):
            got = _compare(ns, out, peers, restart, config, split=split)
        assert (got.level[[40, 41, 120, 200]] == ALARM).all()
        assert got.support[60:65].all() and got.support[90:93].all() and not got.support[:60].any()
        if criterion == Criterion.DYNAMIC_MARGIN:
            assert np.isnan(got.value[[40, 41, 120, 200]]).all() and (got.edge[[40, 41]] == -1).all()
    thesis, _ = _scripted(value, convention="thesis", tipping=tipping, support_count=count)
    got = _compare(ns, thesis, peers, restart, PipelineConfig(), split=3)
    assert not got.support.any()


def test_level_monitor_is_the_oracle_of_the_compiled_hysteresis() -> None:
    """Random margin series (reached now and then, random restarts): the compiled monitor's
    levels are LevelMonitor's, cycle by cycle."""
    rng = np.random.default_rng(20261222)
    for trial in range(20):
        k = 200
        value = np.clip(np.cumsum(rng.normal(0, 0.01, k)) + 0.05, -0.01, 0.2)
        levels = LevelConfig(warn=0.05, alarm=float(rng.uniform(0.0, 0.05)), hysteresis=float(rng.uniform(0, 0.02)),
                             min_duration=float(rng.uniform(0, 0.2)))
        out, peers = _scripted(value)
        restart = rng.random(k) < 0.02
        ns = np.cumsum(rng.integers(1, 30_000_000, k)).astype(np.int64)
        got, _ = lp.decide(ns, out, peers, restart, lp.PolicyState(), PipelineConfig(levels=levels))
        mon = LevelMonitor(levels)
        expected = []
        for j in range(k):
            if restart[j]:
                mon.reset()
            expected.append(mon.update(float(np.float64(ns[j]) * 1e-9), float(value[j]), bool(value[j] <= 1e-9)))
        assert got.level.tolist() == expected, trial


# --- real model outputs: a thesis run in both conventions ---------------------------------------------
@pytest.mark.parametrize("convention", ["physical", "thesis"])
def test_thesis_run_equals_the_oracle(convention: str) -> None:
    s, out = run(4, 3, convention, rate=4.0)
    peers = crit.criteria(out)
    ns = np.round(np.asarray(s.t) * 1e9).astype(np.int64)
    k = ns.shape[0]
    restart = np.zeros(k, bool)
    restart[k // 2] = True
    for criterion in (Criterion.THESIS, Criterion.DYNAMIC_MARGIN, Criterion.ENERGY_MARGIN):
        config = PipelineConfig(criterion=criterion, time_to_tip_warn=2.0)
        got = _compare(ns, *_fields(out, peers), restart, config, split=max(1, k // 5))
        assert len(got) == k and all(got.reasons(j) for j in range(k) if got.level[j] != OK)


def test_driving_values_are_decides() -> None:
    ns, value = _crossings()
    out, peers = _scripted(value)
    value_, edge = lp.driving_values(out, peers, PipelineConfig(criterion=Criterion.FORCE_ANGLE))
    assert _same(value_, value * 2.0) and (edge == 2).all()


def test_state_advances_in_place_and_copies_are_independent() -> None:
    """decide advances the state it is given and returns it; a copy decides the same again."""
    ns, value = _crossings()
    ns, value = ns[:60], value[:60]
    out, peers = _scripted(value)
    config = PipelineConfig()
    head = SimpleNamespace(**{f: (v[:30] if isinstance(v, np.ndarray) else v) for f, v in vars(out).items()})
    head_p = SimpleNamespace(**{f: v[:30] for f, v in vars(peers).items()})
    with pytest.raises(ValueError, match="rows"):
        lp.decide(ns[:30], out, peers, np.zeros(30, bool), lp.PolicyState(), config)
    s0 = lp.PolicyState()
    _, s1 = lp.decide(ns[:30], head, head_p, np.zeros(30, bool), s0, config)
    assert s1 is s0
    kept = s1.copy()
    tail = SimpleNamespace(**{f: (v[30:] if isinstance(v, np.ndarray) else v) for f, v in vars(out).items()})
    tail_p = SimpleNamespace(**{f: v[30:] for f, v in vars(peers).items()})
    a, _ = lp.decide(ns[30:], tail, tail_p, np.zeros(30, bool), s1, config)
    b, _ = lp.decide(ns[30:], tail, tail_p, np.zeros(30, bool), kept, config)
    assert _same(a.level, b.level) and _same(a.time_to_tip, b.time_to_tip)
    assert kept.last_ns == s1.last_ns == int(ns[-1]) and s1.level in (OK, WARN, ALARM)
    assert lp.PolicyState().last_ns is None and lp.PolicyState().level == UNKNOWN


def test_window_grows_past_its_capacity() -> None:
    """A window of more samples than the initial capacity (1 kHz over 0.5 s) in one call and in
    chunks: the same as the oracle."""
    assert lpk.ttk.CAPACITY < 500
    k = 800
    t = np.arange(k) * 0.001
    value = 0.2 - 0.05 * t
    out, peers = _scripted(value)
    config = PipelineConfig(time_to_tip_window=0.5)
    got = _compare(np.round(t * 1e9).astype(np.int64), out, peers, np.zeros(k, bool), config, split=300)
    assert got.time_to_tip[-1] == pytest.approx(value[-1] / 0.05, rel=1e-9)    # the line's root


# --- the compiled time to tip (criteria.TimeToTip) against its plain reference -------------------------
@pytest.mark.parametrize("order", [1, 2])
def test_time_to_tip_equals_the_reference(order: int) -> None:
    rng = np.random.default_rng(100 + order)
    for trial in range(12):
        n = int(rng.integers(1, 600))
        t = np.cumsum(rng.uniform(0.001, 0.05, n))
        if trial % 3 == 0:
            t[n // 2:] -= t[n // 2] * 0.7                    # a jump back: a new history
        m = 0.05 + np.cumsum(rng.normal(0, 0.002, n))
        m[rng.random(n) < 0.02] = np.nan
        cfg = crit.TimeToTipConfig(window=float(rng.uniform(0.2, 2)), order=order,
                                   min_samples=int(rng.integers(order + 1, 8)))
        a = crit.TimeToTip(cfg).run(t, m)
        assert _same(a, ref_ttt.TimeToTip(cfg).run(t, m)), trial
        one = crit.TimeToTip(cfg)
        assert _same(a, np.array([one.update(x, y) for x, y in zip(t, m)])), trial
        assert one.value == a[-1] or (math.isnan(one.value) and math.isnan(a[-1]))


def test_time_to_tip_refuses_a_non_finite_time() -> None:
    with pytest.raises(ValueError, match="non-finite time"):
        crit.TimeToTip().update(math.inf, 1.0)
    assert dataclasses.is_dataclass(crit.TimeToTipConfig())
