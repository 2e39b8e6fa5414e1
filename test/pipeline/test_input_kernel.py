"""The input stage's compiled steps (pipeline/input_kernel.py) and their reasons: the refusal
texts of the node's input stage are today's (the expected strings are what the per-message
Python validation of main at 6e5c4ab printed for these messages); the terrain check and the
selection against plain rules written here; n rows at once equal to one at a time, bit for bit
(the joint-state guard and checks with the filter; the IMU step is in test_estimators.py)."""
from __future__ import annotations

import bisect
import math

import numpy as np
import pytest

from rover_stability.model import frames as fr
from rover_stability.model.rover_parameters import load_params
from rover_stability.pipeline import input_kernel as kern
from rover_stability.pipeline.config import PipelineConfig
from rover_stability.pipeline.estimation import JointFilterState, StampedBuffer
from rover_stability.pipeline.input_stage import InputStage

S = 1_000_000_000
PARAMS = load_params()

#: what main's input stage (6e5c4ab) returned for the messages of test_refusal_texts_are_unchanged
EXPECTED_TEXTS = {
    'imu/ok': '',
    'imu/cov': 'imu has no orientation (orientation_covariance[0] = -1)',
    'imu/w_nan': 'imu angular_velocity is not finite',
    'imu/f_inf': 'imu linear_acceleration is not finite',
    'imu/q_nan': 'imu orientation quaternion is not finite',
    'imu/q_zero': 'imu orientation quaternion is zero',
    'imu/q_unit': 'imu orientation quaternion is not unit (|q| = 1.010000)',
    'imu/q_size': 'imu orientation has 3 values, expected 4',
    'imu/w_text': 'imu angular_velocity is not numeric',
    'imu/cov_text': 'imu orientation_covariance[0] is not numeric',
    'imu/size_and_nan': 'imu angular_velocity has 2 values, expected 3',
    'imu/backwards': 'imu stamp went backwards (1.000000000 s after the last accepted 1.100000000 s)',
    'terrain/ok': '',
    'terrain/gh_nan': 'terrain ground_height is not finite at wheel rr',
    'terrain/sl_inf': 'terrain slope_longitudinal is not finite at wheel lr',
    'terrain/hint': 'terrain contact_hint must be 0, 1 or 2, got 3 at wheel lf',
    'terrain/hint_nan': 'terrain contact_hint is not finite at wheel rr',
    'terrain/size': 'terrain slope_lateral has 3 values, expected 4',
    'terrain/nan_then_size': 'terrain ground_height is not finite at wheel rf',
    'terrain/text': 'terrain slope_longitudinal is not numeric',
    'terrain/backwards': 'terrain stamp went backwards (1.000000000 s after the last accepted 1.070000000 s)',
    'joint/first': 'estimating joint accelerations (first joint state)',
    'joint/ok': '',
    'joint/pos_nan': "joint_states position of joint 'conjunctional_l' is not finite",
    'joint/vel_inf': "joint_states velocity of joint 'shoulder_rr' is not finite",
    'joint/no_vel': 'joint_states has no velocity',
    'joint/size': 'joint_states has 12 names but 11 positions',
    'joint/vsize': 'joint_states has 12 names but 11 velocities',
    'joint/twice': "joint_states has the name 'differential_r' twice",
    'joint/missing': "joint_states lacks joint 'wheel_lr'",
    'joint/text': 'joint_states position/velocity is not numeric',
    'joint/ok2': '',
    'joint/backwards': 'joint_states stamp went backwards (1.000000000 s after the last accepted 1.100000000 s)',
    'joint/gap': 'estimating joint accelerations (estimator reset after a gap of 4.900 s)',
}


def test_refusal_texts_are_unchanged() -> None:
    q1 = [0.0, 0.0, 0.0, 1.0]
    w, f = [0.1, 0.2, 0.3], [0.0, 0.0, 3.7]
    imu = [("ok", (q1, 0.0, w, f)), ("cov", (q1, -1.0, w, f)), ("w_nan", (q1, 0.0, [0.1, math.nan, 0.3], f)),
           ("f_inf", (q1, 0.0, w, [0.0, math.inf, 3.7])), ("q_nan", ([0.0, math.nan, 0.0, 1.0], 0.0, w, f)),
           ("q_zero", ([0.0] * 4, 0.0, w, f)), ("q_unit", ([0.0, 0.0, 0.0, 1.01], 0.0, w, f)),
           ("q_size", ([0.0, 0.0, 1.0], 0.0, w, f)), ("w_text", (q1, 0.0, ["a", 0.2, 0.3], f)),
           ("cov_text", (q1, "x", w, f)), ("size_and_nan", (q1, 0.0, [0.1, 0.2], [0.0, math.nan, 3.7]))]
    got = {}
    stage = InputStage(PARAMS, PipelineConfig())
    for k, (name, args) in enumerate(imu):
        got["imu/" + name] = stage.on_imu(S + k * 10_000_000, *args)
    got["imu/backwards"] = stage.on_imu(S, *imu[0][1])
    z, h = [0.0] * 4, [1, 1, 1, 1]
    ter = [("ok", (z, z, z, h)), ("gh_nan", ([0.0, math.nan, 0.0, 0.0], z, z, h)),
           ("sl_inf", (z, [0.0, 0.0, 0.0, math.inf], z, h)), ("hint", (z, z, z, [1, 1, 3, 1])),
           ("hint_nan", (z, z, z, [1, math.nan, 3, 1])), ("size", (z, z, [0.0] * 3, h)),
           ("nan_then_size", ([math.nan] + [0.0] * 3, z, [0.0] * 3, h)), ("text", (z, ["a"] * 4, z, h))]
    stage = InputStage(PARAMS, PipelineConfig())
    for k, (name, args) in enumerate(ter):
        got["terrain/" + name] = stage.on_terrain(S + k * 10_000_000, *args)
    got["terrain/backwards"] = stage.on_terrain(S, *ter[0][1])
    names = [PipelineConfig().joint_names[j] for j in fr.JOINTS]
    p = [0.1] * 12
    joint = [("first", (names, p, p)), ("ok", (names, p, p)), ("pos_nan", (names, p[:3] + [math.nan] + p[4:], p)),
             ("vel_inf", (names, p, p[:5] + [math.inf] + p[6:])), ("no_vel", (names, p, [])),
             ("size", (names, p[:11], p)), ("vsize", (names, p, p[:11])), ("twice", (names[:11] + [names[0]], p, p)),
             ("missing", (names[:11] + ["other"], p, p)), ("text", (names, ["a"] * 12, p)), ("ok2", (names, p, p))]
    stage = InputStage(PARAMS, PipelineConfig())
    for k, (name, args) in enumerate(joint):
        got["joint/" + name] = stage.on_joint_state(S + k * 10_000_000, *args)
    got["joint/backwards"] = stage.on_joint_state(S, names, p, p)
    got["joint/gap"] = stage.on_joint_state(S + 5 * S, names, p, p)
    assert got == EXPECTED_TEXTS


def _terrain_rule(row: np.ndarray) -> tuple[int, int, int]:
    """The terrain check written plainly: field by field the first non-finite wheel, then a hint
    not in {0, 1, 2}."""
    for f in range(4):
        for w in range(4):
            if not math.isfinite(row[f, w]):
                return kern.TERRAIN_NOT_FINITE, f, w
    for w in range(4):
        if row[3, w] not in (0.0, 1.0, 2.0):
            return kern.TERRAIN_BAD_HINT, 3, w
    return kern.TERRAIN_OK, 0, 0


def test_terrain_rows_follow_the_rule_and_block_equals_one_at_a_time() -> None:
    rng = np.random.default_rng(20261222)
    m = 400
    rows = rng.normal(size=(m, 4, 4))
    rows[:, 3] = rng.integers(0, 3, size=(m, 4))
    bad = rng.random((m, 4, 4))
    rows[bad < 0.02] = np.nan
    rows[bad > 0.99] = np.inf
    rows[:, 3][rng.random((m, 4)) < 0.03] = 3.0
    block = np.empty((m, 3), np.int64)
    kern.terrain_rows(rows, block)
    one = np.empty((1, 3), np.int64)
    for i in range(m):
        kern.terrain_rows(rows[i:i + 1], one)
        assert tuple(one[0]) == tuple(block[i]) == _terrain_rule(rows[i]), i
    assert {int(s) for s in block[:, 0]} == {kern.TERRAIN_OK, kern.TERRAIN_NOT_FINITE, kern.TERRAIN_BAD_HINT}


def test_select_rows_is_the_latest_at_or_before_within_the_timeout() -> None:
    rng = np.random.default_rng(3)
    m, n, timeout = 300, 500, 0.05
    sample = np.sort(rng.integers(0, 3 * S, m)).astype(np.int64)
    sample[50:53] = sample[50]                                  # repeated stamps (a refused repeat)
    usable = rng.random(m) > 0.1
    t = rng.integers(-S // 10, 3 * S + S // 10, n).astype(np.int64)
    block, age = np.empty((n, 2), np.int64), np.empty(n)
    kern.select_rows(sample, usable, 0, m, t, timeout, False, block, age)
    one, one_age = np.empty((1, 2), np.int64), np.empty(1)
    listed = sample.tolist()
    for i in range(n):
        kern.select_rows(sample, usable, 0, m, t[i:i + 1], timeout, False, one, one_age)
        assert tuple(one[0]) == tuple(block[i]) and (one_age[0] == age[i] or math.isnan(age[i]))
        j = bisect.bisect_right(listed, int(t[i])) - 1
        assert block[i, 0] == j
        if j < 0:
            expected = kern.SELECT_NOT_BEFORE
        elif (int(t[i]) - listed[j]) * 1e-9 > timeout:
            expected = kern.SELECT_STALE
        else:
            expected = kern.SELECT_OK if usable[j] else kern.SELECT_REFUSED
        assert block[i, 1] == expected, i
    assert set(block[:, 1].tolist()) == {kern.SELECT_OK, kern.SELECT_NOT_BEFORE, kern.SELECT_STALE,
                                         kern.SELECT_REFUSED}
    kern.select_rows(sample, usable, 0, m, t, timeout, True, block, age)     # samples arriving in stamp order
    assert set(block[block[:, 0] < 0, 1].tolist()) == {kern.SELECT_MISSING}
    kern.select_rows(sample, usable, 100, 200, t, timeout, False, block, age)     # a buffer's kept range
    for i in range(n):
        j = bisect.bisect_right(listed, int(t[i]), 100, 200) - 1
        assert block[i, 0] == (j if j >= 100 else -1)
    kern.select_rows(sample, usable, 7, 7, t, timeout, False, block, age)
    assert set(block[:, 1].tolist()) == {kern.SELECT_MISSING}


def _arrival_stamps(m: int, seed: int) -> np.ndarray:
    """m stamps (ns) in arrival order: 100 Hz with late ones, repeats and runs behind the newest."""
    rng = np.random.default_rng(seed)
    ns = (np.arange(m) * 10_000_000 + rng.integers(0, 3_000_000, m)).astype(np.int64)
    late = rng.random(m) < 0.08
    ns[late] -= rng.integers(0, 60_000_000, int(late.sum()))        # up to 6 steps late
    ns[rng.random(m) < 0.03] = 0
    ns[1:][ns[1:] == 0] = ns[:-1][ns[1:] == 0]                       # repeats
    return ns


def test_guard_rows_is_the_nodes_stamp_guard() -> None:
    """The batch's stamp guard over a recording in arrival order (guard_rows) == the node's
    StampGuard fed one message at a time as the input stage feeds it (check; accept what it
    passes; a refusal held at the last accepted stamp) == in blocks; a late sample after a later
    one is refused even when it is after the message before it."""
    from rover_stability.pipeline.input_stage import StampGuard

    ns = _arrival_stamps(2000, 4)
    refused, buffered = np.empty(ns.size, np.bool_), np.empty(ns.size, np.int64)
    kern.guard_rows(ns, np.zeros(2, np.int64), buffered, refused)
    guard = StampGuard("imu")
    for i, stamp in enumerate(ns.tolist()):
        err = guard.check(stamp)
        assert (err is not None) == refused[i], i
        if err is None:
            guard.accept(stamp)
        assert buffered[i] == guard.last_accepted, i
    assert np.all(np.diff(buffered) >= 0) and 50 < refused.sum() < 500
    assert np.any(refused[1:] & (ns[1:] > ns[:-1]))                  # after the previous one, refused
    state = np.zeros(2, np.int64)
    parts_r, parts_b = np.empty(ns.size, np.bool_), np.empty(ns.size, np.int64)
    for a in range(0, ns.size, 37):
        kern.guard_rows(ns[a:a + 37], state, parts_b[a:a + 37], parts_r[a:a + 37])
    assert np.array_equal(parts_r, refused) and np.array_equal(parts_b, buffered)


@pytest.mark.parametrize(("duration", "max_len"), [(0.05, 20000), (10.0, 7)])
def test_the_batch_windows_are_the_nodes_buffer_when_each_cycle_ran(duration: float, max_len: int) -> None:
    """pipeline/batch._windows: the samples a StampedBuffer holds when each cycle runs (pruned
    to `duration` behind the newest, one older kept, and to max_len), for cycles arriving among
    the samples (log times), equal the buffer's own window then."""
    from rover_stability.pipeline.batch import _windows

    rng = np.random.default_rng(5)
    m = 600
    buffered = np.sort(rng.integers(0, 3 * S, m)).astype(np.int64)
    buffered[100:104] = buffered[100]                                # refusals held at one stamp
    sample_log = np.sort(rng.integers(0, 3 * S, m)).astype(np.int64)
    joint_log = np.sort(rng.integers(-S // 10, 3 * S + S // 10, 400)).astype(np.int64)
    lo, hi = _windows(buffered, sample_log, joint_log, duration, max_len)
    buf: StampedBuffer[int] = StampedBuffer(duration, max_len=max_len)
    k = 0
    for i, t in enumerate(joint_log.tolist()):
        while k < m and sample_log[k] <= t:                          # received before the cycle
            buf.append(int(buffered[k]), k)
            k += 1
        _ns, _ok, a, b = buf.window()
        assert (hi[i], lo[i] if len(buf) else 0) == (k, buf.item(0) if len(buf) else 0), i
        assert b - a == hi[i] - lo[i]
    assert len(set((hi - lo).tolist())) > 3


def test_stamped_buffer_arrays_follow_its_items_through_pruning_and_compaction() -> None:
    buf: StampedBuffer[int] = StampedBuffer(0.5, max_len=150)
    for k in range(1000):
        buf.append(k * 5_000_000, k, usable=k % 7 != 0)           # 200 Hz for 5 s: compacts several times
        assert buf.stamps.shape == buf.usable.shape == (len(buf),)
        assert buf.stamps[-1] == k * 5_000_000 and buf.item(len(buf) - 1) == k
    # kept: the samples within 0.5 s of the newest and the last one before that horizon
    first = bisect.bisect_left(list(range(0, 1000 * 5_000_000, 5_000_000)), 999 * 5_000_000 - S // 2) - 1
    assert len(buf) == 1000 - first == 102
    np.testing.assert_array_equal(buf.stamps, np.arange(first, 1000) * 5_000_000)
    np.testing.assert_array_equal(buf.usable, np.arange(first, 1000) % 7 != 0)
    short: StampedBuffer[int] = StampedBuffer(10.0, max_len=30)                # max_len bounds it
    for k in range(500):
        short.append(k, k)
    assert len(short) == 30 and short.item(0) == 470 and short.latest_at(469) is None


@pytest.mark.parametrize("tau", [0.0, 0.02])
def test_joint_rows_guard_checks_and_filter_block_equals_one_at_a_time(tau: float) -> None:
    rng = np.random.default_rng(11)
    n = 200
    ns = (S + np.cumsum(rng.uniform(0.005, 0.03, n) * S)).astype(np.int64)
    ns[[60, 61]] = ns[59]                                       # repeated: the guard refuses them
    ns[120] = ns[100]                                           # backwards
    ns[150:] += S                                               # a gap: the filter restarts
    rows = np.zeros((n, kern.JOINT_COLUMNS))
    rows[:, :24] = rng.normal(size=(n, 24))
    rows[[10, 80], 3] = np.nan
    rows[[20], 12 + 7] = np.inf
    meta = np.zeros((n, 2), np.int64)
    meta[[30, 90], 0] = kern.JOINT_PRE_REFUSED
    block_rows, block_meta = rows.copy(), meta.copy()
    state = JointFilterState()
    kern.joint_rows(ns, block_rows, block_meta, state.ints, state.floats, tau, 0.5)
    one = JointFilterState()
    for i in range(n):
        r, mt = rows[i:i + 1].copy(), meta[i:i + 1].copy()
        kern.joint_rows(ns[i:i + 1], r, mt, one.ints, one.floats, tau, 0.5)
        np.testing.assert_array_equal(r, block_rows[i:i + 1])
        np.testing.assert_array_equal(mt, block_meta[i:i + 1])
    np.testing.assert_array_equal(one.ints, state.ints)
    np.testing.assert_array_equal(one.floats, state.floats)
    status = block_meta[:, 0]
    assert status[[60, 61, 120]].tolist() == [kern.JOINT_BACKWARDS] * 3 and block_meta[120, 1] == ns[119]
    assert status[[10, 80]].tolist() == [kern.JOINT_POSITION_NOT_FINITE] * 2 and block_meta[10, 1] == 3
    assert status[20] == kern.JOINT_VELOCITY_NOT_FINITE and block_meta[20, 1] == 7
    assert status[[30, 90]].tolist() == [kern.JOINT_PRE_REFUSED] * 2
    assert status[[0, 150]].tolist() == [kern.JOINT_PENDING] * 2 and block_rows[150, kern.J_GAP] > 0.5
    assert np.isnan(block_rows[0, kern.J_GAP]) and (status == kern.JOINT_OK).sum() == n - 10
