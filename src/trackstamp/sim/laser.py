"""A SICK LMS291 in a 2D world: exact ray casting against segments and circles, then the
sensor's imperfections (range noise, 1 cm quantisation, dropouts, mixed pixels at edges).

Exact and vectorised: for every primitive we find the beams inside its angular extent, so the
work is one (beam, primitive) pair per beam that can hit it, not beams x primitives; the
nearest hit per beam is a lexsort. Written by hand because ray casting libraries are 3D
(Open3D, trimesh) and far slower for 361 rays against a few hundred shapes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

NO_HIT = -1
MIXED = -2


@dataclass(frozen=True)
class LaserSpec:
    """Beam layout and imperfections. 0.5 deg: 361 beams at 37.5 Hz; 1 deg: 181 at 75 Hz."""

    n_beams: int = 361
    angle_min_rad: float = -np.pi / 2
    angle_increment_rad: float = np.pi / 360
    rate_hz: float = 37.5
    max_range_m: float = 80.0
    min_range_m: float = 0.1
    range_sigma_m: float = 0.015
    range_quantum_m: float = 0.01
    dropout_prob: float = 0.003
    mixed_pixel_prob: float = 0.5

    @staticmethod
    def for_mode(mode: str, **kw) -> LaserSpec:
        if mode == "1deg":
            return LaserSpec(n_beams=181, angle_increment_rad=np.pi / 180, rate_hz=75.0, **kw)
        if mode == "0.5deg":
            return LaserSpec(**kw)
        raise ValueError(f"unknown laser mode {mode!r} (0.5deg or 1deg)")

    @property
    def angles_rad(self) -> np.ndarray:
        return self.angle_min_rad + self.angle_increment_rad * np.arange(self.n_beams)


def _beam_ranges(lo: np.ndarray, hi: np.ndarray, spec: LaserSpec) -> tuple[np.ndarray, np.ndarray]:
    """First beam index and count of beams whose angle lies in [lo, hi] (per primitive)."""
    i0 = np.ceil((lo - spec.angle_min_rad) / spec.angle_increment_rad - 1e-9).astype(np.int64)
    i1 = np.floor((hi - spec.angle_min_rad) / spec.angle_increment_rad + 1e-9).astype(np.int64)
    i0 = np.clip(i0, 0, spec.n_beams)
    i1 = np.clip(i1, -1, spec.n_beams - 1)
    return i0, np.maximum(0, i1 - i0 + 1)


def _pairs(i0: np.ndarray, cnt: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(primitive index, beam index) for every beam of every primitive."""
    total = int(cnt.sum())
    prim = np.repeat(np.arange(len(cnt)), cnt)
    first = np.cumsum(cnt) - cnt
    beam = np.arange(total) - np.repeat(first, cnt) + np.repeat(i0, cnt)
    return prim, beam


def cast_rays(spec: LaserSpec, seg_p0: np.ndarray, seg_p1: np.ndarray, seg_id: np.ndarray,
              circ_c: np.ndarray, circ_r: np.ndarray, circ_id: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Exact ranges from the laser origin (primitives in the laser frame).

    Returns ``ranges_m`` (n_beams,) with +inf where nothing lies within ``max_range_m``, and
    ``hit_id`` (n_beams,) the id of the primitive hit (NO_HIT for none).
    """
    r, h = cast_rays_batch(spec, 1, seg_p0, seg_p1, seg_id, np.zeros(len(seg_p0), dtype=np.int64),
                           circ_c, circ_r, circ_id, np.zeros(len(circ_c), dtype=np.int64))
    return r[0], h[0]


def cast_rays_batch(spec: LaserSpec, n_scans: int, seg_p0: np.ndarray, seg_p1: np.ndarray,
                    seg_id: np.ndarray, seg_scan: np.ndarray, circ_c: np.ndarray, circ_r: np.ndarray,
                    circ_id: np.ndarray, circ_scan: np.ndarray,
                    seg_one_sided: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """``cast_rays`` for ``n_scans`` scans at once: every primitive carries the index of the
    scan it belongs to (``seg_scan``, ``circ_scan``) and is given in that scan's laser frame.

    ``seg_one_sided`` marks edges of closed counter-clockwise outlines (buildings, cars): seen
    from outside, their back faces are always hidden by their front faces, so they are skipped
    (exact, and it halves the work).
    Returns (n_scans, n_beams) ranges and hit ids."""
    n = spec.n_beams
    ca = np.cos(spec.angles_rad)
    sa = np.sin(spec.angles_rad)
    beams_all, t_all, id_all = [], [], []
    if len(seg_p0) and seg_one_sided is not None:
        e = seg_p1 - seg_p0
        back = seg_one_sided & (seg_p0[:, 0] * e[:, 1] - seg_p0[:, 1] * e[:, 0] >= 0)
        keep = ~back
        seg_p0, seg_p1, seg_id, seg_scan = seg_p0[keep], seg_p1[keep], seg_id[keep], seg_scan[keep]
    if len(seg_p0):
        a0 = np.arctan2(seg_p0[:, 1], seg_p0[:, 0])
        a1 = np.arctan2(seg_p1[:, 1], seg_p1[:, 0])
        diff = (a1 - a0 + np.pi) % (2 * np.pi) - np.pi
        lo = np.where(diff >= 0, a0, a1)
        hi = lo + np.abs(diff)
        ok = hi <= np.pi  # arcs through the back never meet the 180 deg field
        i0, cnt = _beam_ranges(lo, hi, spec)
        cnt = np.where(ok, cnt, 0)
        prim, beam = _pairs(i0, cnt)
        # the beam lies inside the segment's angular extent, so the ray meets the segment's
        # line within the segment; only the range t = (p0 x e) / (u x e) is needed
        e = seg_p1 - seg_p0
        cr_p0e = seg_p0[:, 0] * e[:, 1] - seg_p0[:, 1] * e[:, 0]
        ex, ey = e[prim, 0], e[prim, 1]
        den = ca[beam] * ey - sa[beam] * ex
        good = np.abs(den) > 1e-12
        t = cr_p0e[prim] / np.where(good, den, 1.0)
        good &= (t > 0) & (t <= spec.max_range_m)
        beams_all.append(beam[good] + n * seg_scan[prim[good]])
        t_all.append(t[good])
        id_all.append(seg_id[prim[good]])
    if len(circ_c):
        d = np.hypot(circ_c[:, 0], circ_c[:, 1])
        ok = d > circ_r
        half = np.arcsin(np.clip(circ_r / np.maximum(d, 1e-9), 0, 1))
        ac = np.arctan2(circ_c[:, 1], circ_c[:, 0])
        i0, cnt = _beam_ranges(ac - half, ac + half, spec)
        cnt = np.where(ok, cnt, 0)
        prim, beam = _pairs(i0, cnt)
        cx, cy = circ_c[prim, 0], circ_c[prim, 1]
        ux, uy = ca[beam], sa[beam]
        proj = ux * cx + uy * cy
        cross = ux * cy - uy * cx
        disc = circ_r[prim] ** 2 - cross ** 2
        good = disc >= 0
        t = proj - np.sqrt(np.maximum(disc, 0.0))
        good &= (t > 0) & (t <= spec.max_range_m)
        beams_all.append(beam[good] + n * circ_scan[prim[good]])
        t_all.append(t[good])
        id_all.append(circ_id[prim[good]])
    ranges = np.full(n_scans * n, np.inf)
    hit = np.full(n_scans * n, NO_HIT, dtype=np.int64)
    if beams_all:
        key = np.concatenate(beams_all)
        t = np.concatenate(t_all)
        ids = np.concatenate(id_all)
        if len(key):
            order = np.lexsort((t, key))
            k = key[order]
            first = np.r_[True, k[1:] != k[:-1]]
            sel = order[first]
            ranges[key[sel]] = t[sel]
            hit[key[sel]] = ids[sel]
    return ranges.reshape(n_scans, n), hit.reshape(n_scans, n)


def apply_sensor_model(ranges_m: np.ndarray, hit_id: np.ndarray, spec: LaserSpec,
                       rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Measured ranges from exact ones ((n,) or (B, n) arrays): mixed pixels, Gaussian noise,
    quantisation, dropouts.

    Mixed pixels: where neighbouring beams hit different objects more than 0.3 m apart, the
    beam on the far side of the edge returns, with probability ``mixed_pixel_prob``, a range
    between the two (its footprint straddles the edge); its id becomes MIXED. Dropouts grow
    with range (weak returns): p = dropout_prob * (1 + 4 (r / max_range)^2).
    Returns (measured ranges, ids) of the input's shape.
    """
    shape = ranges_m.shape
    r = np.atleast_2d(ranges_m).copy()
    ids = np.atleast_2d(hit_id).copy()
    hid = np.atleast_2d(hit_id)
    b, n = r.shape
    if spec.mixed_pixel_prob > 0 and n > 1:
        a, c = r[:, :-1], r[:, 1:]
        fin = np.isfinite(a) & np.isfinite(c)
        jump = np.abs(np.subtract(a, c, out=np.zeros_like(a), where=fin)) > 0.3
        both = fin & (hid[:, :-1] != hid[:, 1:]) & jump
        row, edge = np.nonzero(both & (rng.random((b, n - 1)) < spec.mixed_pixel_prob))
        if len(edge):
            far = np.where(a[row, edge] > c[row, edge], edge, edge + 1)
            near = np.where(a[row, edge] > c[row, edge], edge + 1, edge)
            w = rng.uniform(0.15, 0.85, len(edge))
            r[row, far] = r[row, near] + w * (r[row, far] - r[row, near])
            ids[row, far] = MIXED
    finite = np.isfinite(r)
    noise = rng.normal(0.0, spec.range_sigma_m, r.shape)
    r = np.where(finite, r + noise, r)
    if spec.range_quantum_m > 0:
        r = np.where(finite, np.round(r / spec.range_quantum_m) * spec.range_quantum_m, r)
    p_drop = spec.dropout_prob * (1 + 4 * (np.where(finite, r, 0.0) / spec.max_range_m) ** 2)
    drop = finite & (rng.random(r.shape) < p_drop)
    out = finite & ((r > spec.max_range_m) | (r < spec.min_range_m))
    r = np.where(drop | out, np.inf, r)
    ids = np.where(drop | out, NO_HIT, ids)
    return r.reshape(shape), ids.reshape(shape)
