"""Helpers of the model's fast path: component-first 3-vectors and 3x3 matrices, and a cache of
per-parameter constants.

The public model functions take and return arrays with the sample axis first and the components
last, e.g. points (N, 4, 5, 3) and rotations (N, 4, 5, 3, 3). Inside, the model works on the
same data with the components FIRST and the samples LAST, e.g. (3, 4, 5, N) and
(3, 3, 4, 5, N): a cross product or a matrix product over every link of every leg of every
sample is then a handful of whole-array operations (one sample, RoverModel.step, costs few numpy
calls), and each operation runs along the long, contiguous sample axis (many samples,
RoverModel.evaluate, stream through memory). `soa`/`aos` convert between the two layouts as
views (no copy): swapping the first and the last axis.

Everything here is elementwise multiply/add/subtract with sums in a fixed order (left to
right over the summed index: numpy reduces fewer than 8 terms in order; see `sum_axis` for
more). No BLAS (matmul) and no einsum: their kernels may fuse
multiply-adds or reorder sums depending on array sizes, and the model must give the same numbers
for one sample as for many.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import Any, TypeVar

import numpy as np

#: Rolled component indices (1, 2, 0) and (2, 0, 1).
_ROLL1 = np.array([1, 2, 0])
_ROLL2 = np.array([2, 0, 1])
#: Up to this many elements per operand `cross` gathers rolled copies (fewest numpy calls);
#: above it, it writes component by component (less memory traffic). Same expression either way.
_SMALL = 3 * 2048


def _swap_first_last(ndim: int) -> tuple[int, ...]:
    return (ndim - 1,) + tuple(range(1, ndim - 1)) + (0,)


def soa(v: np.ndarray) -> np.ndarray:
    """(N, ..., 3) -> (3, ..., N) view."""
    v = np.asarray(v)
    return v.transpose(_swap_first_last(v.ndim))


def aos(v: np.ndarray) -> np.ndarray:
    """(3, ..., N) -> (N, ..., 3) view."""
    return v.transpose(_swap_first_last(v.ndim))


def soa_mat(m: np.ndarray) -> np.ndarray:
    """(N, ..., 3, 3) -> (3, 3, ..., N) view: out[i, j, ..., n] = m[n, ..., i, j]."""
    m = np.asarray(m)
    k = m.ndim
    return m.transpose((k - 2, k - 1) + tuple(range(1, k - 2)) + (0,))


def aos_mat(m: np.ndarray) -> np.ndarray:
    """(3, 3, ..., N) -> (N, ..., 3, 3) view."""
    k = m.ndim
    return m.transpose((k - 1,) + tuple(range(2, k - 1)) + (0, 1))


def stack1(arrays: list[np.ndarray]) -> np.ndarray:
    """Component-first arrays (3, ...) of one shape -> (3, k, ...) (numpy.stack(axis=1), which
    costs several times more for small arrays)."""
    a0 = arrays[0]
    out = np.empty((a0.shape[0], len(arrays)) + a0.shape[1:], dtype=np.result_type(*arrays))
    for i, a in enumerate(arrays):
        out[:, i] = a
    return out


def cross(a: np.ndarray, b: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    """Cross products of component-first vectors a, b (3, ...) (broadcasting) -> (3, ...)
    (written to `out` if given; it must not overlap a or b).

    The expression of numpy.cross: (a1 b2 - a2 b1, a2 b0 - a0 b2, a0 b1 - a1 b0).
    """
    if a.size <= _SMALL and b.size <= _SMALL:
        return np.subtract(a.take(_ROLL1, 0) * b.take(_ROLL2, 0), a.take(_ROLL2, 0) * b.take(_ROLL1, 0), out=out)
    if out is None:
        out = np.empty(np.broadcast_shapes(a.shape, b.shape), dtype=np.result_type(a, b))
    a0, a1, a2 = a
    b0, b1, b2 = b
    np.subtract(np.multiply(a1, b2, out=out[0]), a2 * b1, out=out[0])
    np.subtract(np.multiply(a2, b0, out=out[1]), a0 * b2, out=out[1])
    np.subtract(np.multiply(a0, b1, out=out[2]), a1 * b0, out=out[2])
    return out


def dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Dot products of component-first vectors (3, ...) -> (...): (a0 b0 + a1 b1) + a2 b2."""
    return np.add.reduce(a * b, axis=0)


def matvec(m: np.ndarray, v: np.ndarray) -> np.ndarray:
    """m v for component-first matrices m (3, 3, ...) and vectors v (3, ...) -> (3, ...)."""
    return np.add.reduce(m * v[None], axis=1)


def matTvec(m: np.ndarray, v: np.ndarray) -> np.ndarray:
    """m^T v for component-first matrices m (3, 3, ...) and vectors v (3, ...) -> (3, ...)."""
    return np.add.reduce(m * v[:, None], axis=0)


def matmul(a: np.ndarray, b: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    """a b for component-first matrices a, b (3, 3, ...) -> (3, 3, ...) (written to `out` if
    given): out[i, k] = (a[i, 0] b[0, k] + a[i, 1] b[1, k]) + a[i, 2] b[2, k]."""
    return np.add.reduce(a[:, :, None] * b[None], axis=1, out=out)


def sum_axis(x: np.ndarray, axis: int) -> np.ndarray:
    """Sum over a short axis (not the last) in an order that does not depend on the other axes'
    sizes: numpy sums fewer than 8 terms in order, but may sum 8 or more pairwise when the other
    axes have size 1 (one sample); so sum in blocks of 7, then add the blocks in order."""
    k = x.shape[axis]
    if k < 8:
        return np.add.reduce(x, axis=axis)
    parts = [np.add.reduce(x[(slice(None),) * (axis % x.ndim) + (slice(i, i + 7),)], axis=axis) for i in range(0, k, 7)]
    out = parts[0]
    for part in parts[1:]:
        out += part
    return out


def accumulate(x: np.ndarray, axis: int) -> np.ndarray:
    """Running sums along a short axis, in place: x[k] = x[k-1] + x[k] for k = 1, 2, ...

    For few samples one numpy.add.accumulate call; for many a loop of whole-slice additions
    (accumulate's inner loop runs along the short axis). The same additions either way."""
    if x.shape[-1] <= 32:
        return np.add.accumulate(x, axis=axis, out=x)
    x_ = np.moveaxis(x, axis, 0)
    for k in range(1, x_.shape[0]):
        np.add(x_[k - 1], x_[k], out=x_[k])
    return x


F = TypeVar("F", bound=Callable[..., Any])


def per_params(fn: F) -> F:
    """Cache fn(params) -> constants per RoverParams object (parameters are immutable; the
    cache holds the few most recent objects, keyed by identity)."""
    cache: dict[int, tuple[Any, Any]] = {}

    @functools.wraps(fn)
    def cached(params: Any) -> Any:
        hit = cache.get(id(params))
        if hit is not None and hit[0] is params:
            return hit[1]
        value = fn(params)
        if len(cache) >= 8:
            cache.pop(next(iter(cache)))
        cache[id(params)] = (params, value)
        return value

    return cached  # type: ignore[return-value]
