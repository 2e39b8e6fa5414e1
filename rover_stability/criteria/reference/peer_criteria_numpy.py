"""The peer criteria in numpy, vectorised over N samples: the test oracle of the compiled ones.

criteria/criteria_kernel.py computes what `criteria` here computes, one sample at a time in
compiled scalar code (peer_criteria.criteria calls it); this is the formulation it replaced,
kept as it was (the formulas: peer_criteria's module docstring). One difference, by design: this
`hull_wheels` takes the polygon from a ModelOutput's edge_margin when its support equals the one
asked for (all samples or none), the kernel always runs the model kernel's side test on the
contacts; both are the same polygon (the same test on the same points, up to the order of three
additions in the thesis's axes), test/criteria/test_criteria_kernel.py checks it.
"""
from __future__ import annotations

import numpy as np

from rover_stability.criteria.peer_criteria import _EPS, CLOCKWISE, EDGE_WHEELS, CriteriaInput, CriteriaOutput
from rover_stability.model import support as sp


def edge_wheels(support: np.ndarray) -> np.ndarray:
    """(N, 4, 2) start/end wheel of each edge's axis for a support set (N, 4) bool.

    A start wheel out of the support set is replaced by the previous supporting wheel of the
    clockwise cycle, an end wheel by the next one (so the triangle's side spans the gap). Rows
    with fewer than two supporting wheels get -1.
    """
    support = np.asarray(support, dtype=bool)
    n = support.shape[0]
    pos = np.empty(4, dtype=int)
    pos[CLOCKWISE] = np.arange(4)                       # cycle position of each wheel
    sup_cycle = support[:, CLOCKWISE]                   # (N, 4) support in cycle order
    out = np.full((n, 4, 2), -1, dtype=int)
    for e, (s, t) in enumerate(EDGE_WHEELS):
        back = (pos[s] - np.arange(4)) % 4              # s, its predecessor, ...
        fwd = (pos[t] + np.arange(4)) % 4               # t, its successor, ...
        ks = back[np.argmax(sup_cycle[:, back], axis=1)]
        kt = fwd[np.argmax(sup_cycle[:, fwd], axis=1)]
        out[:, e, 0] = CLOCKWISE[ks]
        out[:, e, 1] = CLOCKWISE[kt]
    out[support.sum(axis=1) < 2] = -1
    return out


_PAIR_LIST: list[tuple[int, int]] = [(int(a), int(b)) for a, b in sp.PAIRS]


def hull_wheels(out: CriteriaInput, support: np.ndarray) -> np.ndarray:
    """(N, 4) bool: the supporting wheels that are vertices of the support polygon
    (support.hull_wheels). A ModelOutput computed with the same support set carries its polygon
    (edge_margin's edges): taken from there; otherwise computed from the contact points and
    surface normals (vertical normals when `out` has none)."""
    em = getattr(out, "edge_margin", None)
    own = getattr(out, "support", None)
    if em is not None and own is not None and support.shape[0] == 1 and own.shape == support.shape:
        if own[0].tolist() == support[0].tolist():
            present = [m == m for m in em[0].tolist()]               # not NaN
            wheels = [False] * 4
            for (a, b), p in zip(_PAIR_LIST, present):
                if p:
                    wheels[a] = wheels[b] = True
            return np.array([wheels])
    if em is not None and own is not None and np.array_equal(own, support):
        is_edge = ~np.isnan(np.asarray(em))
        hull = np.zeros(support.shape, bool)
        for k, (a, b) in enumerate(sp.PAIRS.tolist()):
            hull[:, a] |= is_edge[:, k]
            hull[:, b] |= is_edge[:, k]
        return hull
    P = np.asarray(out.contact_points, dtype=float)
    normals = getattr(out, "surface_normals", None)
    if normals is None:
        normals = np.broadcast_to(np.array([0.0, 0.0, 1.0]), P.shape)
    return sp.hull_wheels(P, normals, support)


def _dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.sum(a * b, axis=-1)


def criteria(out: CriteriaInput, support: np.ndarray | None = None) -> CriteriaOutput:
    """The four peer criteria per edge for N samples (see the module docstring for the formulas).

    out: a ModelOutput (or a CriteriaInput). support: (N, 4) bool wheels spanning the support
    polygon (default all four; pass support_from_hint(inp.contact_hint) for the wheels known to
    be on the ground).
    """
    P = np.asarray(out.contact_points, dtype=float)            # (N, 4, 3)
    c = np.asarray(out.centre_of_mass, dtype=float)            # (N, 3)
    F = np.asarray(out.applied_force, dtype=float)             # (N, 3)
    Mo = np.asarray(out.applied_moment, dtype=float)           # (N, 3)
    W = float(out.weight)
    n = P.shape[0]
    if P.shape != (n, 4, 3) or c.shape != (n, 3) or F.shape != (n, 3) or Mo.shape != (n, 3):
        raise ValueError("criteria: expected contact_points (N, 4, 3) and centre_of_mass, "
                         "applied_force, applied_moment (N, 3)")
    if not (np.isfinite(W) and W > 0):
        raise ValueError(f"criteria: the weight must be positive, got {W!r}")
    if support is None:
        support = np.ones((n, 4), dtype=bool)
    support = np.asarray(support, dtype=bool)
    if support.shape != (n, 4):
        raise ValueError(f"criteria: support must have shape ({n}, 4), got {support.shape}")
    hull = hull_wheels(out, support)
    ew = edge_wheels(hull)                                     # (N, 4, 2)
    defined = ew[:, 0, 0] >= 0
    idx = np.where(ew >= 0, ew, 0)
    rows = np.arange(n)[:, None]
    pa = P[rows, idx[:, :, 0]]                                 # (N, 4, 3)
    pb = P[rows, idx[:, :, 1]]
    cc = c[:, None, :]
    FF = np.broadcast_to(F[:, None, :], pa.shape)
    d = pb - pa
    d[~defined] = (1.0, 0.0, 0.0)                              # placeholders, NaN at the end
    a = d / np.linalg.norm(d, axis=-1, keepdims=True)          # unit axes, clockwise

    # static stability margin: horizontal signed distance, interior on the right of the
    # clockwise edge -> ssm = -(e_h x r_h)_z / |e_h|
    dh = d[..., :2]
    rh = (cc - pa)[..., :2]
    len_h = np.linalg.norm(dh, axis=-1)
    with np.errstate(divide="ignore", invalid="ignore"):
        ssm = -(dh[..., 0] * rh[..., 1] - dh[..., 1] * rh[..., 0]) / len_h

    # normalised energy stability margin
    r = (cc - pa) - _dot(cc - pa, a)[..., None] * a             # perpendicular edge line -> c
    cos_psi = np.sqrt(np.clip(1.0 - a[..., 2] ** 2, 0.0, 1.0))
    h = np.maximum(np.linalg.norm(r, axis=-1) * cos_psi - r[..., 2], 0.0)
    nesm = np.where(ssm < 0, -h, h)

    # dynamic stability margin: moment of the applied load about the directed edge line
    m_edge = _dot(Mo[:, None, :] - np.cross(pa, FF), a)
    dsm = m_edge / W

    # force-angle stability measure
    nc = Mo - np.cross(c, F)                                   # net moment about c
    l_vec = (pb - cc) - _dot(pb - cc, a)[..., None] * a
    l_len = np.linalg.norm(l_vec, axis=-1)
    l_hat = l_vec / np.maximum(l_len, _EPS)[..., None]
    f_perp = FF - _dot(FF, a)[..., None] * a
    n_ax = _dot(nc[:, None, :], a)[..., None] * a
    f_n = np.cross(l_hat, n_ax) / np.maximum(l_len, _EPS)[..., None]
    f_star = f_perp + f_n
    fs_len = np.linalg.norm(f_star, axis=-1)
    # f* and l are both normal to the axis: the signed angle from l to f* about the axis,
    # sigma * arccos(f*^ . l^), computed as atan2 (accurate near 0)
    theta = np.arctan2(_dot(np.cross(f_star, l_hat), a), _dot(f_star, l_hat))
    theta = np.where(fs_len > _EPS * max(W, 1.0), theta, 0.0)
    fasm = theta * np.linalg.norm(F, axis=-1)[:, None]

    # two supporting wheels: a segment has no inside
    two = hull.sum(axis=1) == 2
    vals = []
    for v in (fasm, theta, ssm, nesm, dsm):
        v = np.where(two[:, None], -np.abs(v), v)
        v = np.where(defined[:, None], v, np.nan)
        vals.append(v)
    fasm, theta, ssm, nesm, dsm = vals
    return CriteriaOutput(
        force_angle=fasm, force_angle_angle=theta, static_margin=ssm, energy_margin=nesm,
        dynamic_margin=dsm,
        force_angle_min=fasm.min(axis=1), static_margin_min=ssm.min(axis=1),
        energy_margin_min=nesm.min(axis=1), dynamic_margin_min=dsm.min(axis=1),
        edge_wheels=ew, support=support,
    )
