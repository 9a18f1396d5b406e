"""Procedural campus streets: a seeded grid of two-lane streets with sidewalks, crossings,
traffic lights, buildings with gaps, walls, hedges, trees, poles and parked cars.

Written by hand because no library makes a street scene that is at the same time a 2D laser
world (segments and circles at scan height) and a 3D camera world (boxes, cylinders, ground
polygons). Frames: the world frame is ``odom``-like, metres, x east, y north, z up.
Traffic drives on the left (Sydney, where the paper's data come from).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

DIRS = np.array([[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [0.0, -1.0]])  # E N W S
"""Unit directions, indexed 0..3; axis of a direction = index % 2 (0: along x, 1: along y)."""

# Kinds of static laser primitives (for tests and the preview).
K_BUILDING, K_WALL, K_PARKED, K_TRUNK, K_POLE, K_BUSH = 0, 1, 2, 3, 4, 5


def left_normal(d: np.ndarray) -> np.ndarray:
    return np.array([-d[1], d[0]])


@dataclass
class Route:
    """A path for one agent: polyline ``points_m`` (n, 2), arc length ``s_m`` (n,), a speed
    limit per vertex ``vmax_mps`` (n,) and stop points: ``stop_s_m`` (k,), the light
    ``stop_node`` (k,) and the axis that must be green to pass ``stop_axis`` (k,)."""

    points_m: np.ndarray
    vmax_mps: np.ndarray
    stop_s_m: np.ndarray
    stop_node: np.ndarray
    stop_axis: np.ndarray
    s_m: np.ndarray = field(init=False)
    heading_rad: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        d = np.linalg.norm(np.diff(self.points_m, axis=0), axis=1)
        keep = np.r_[True, d > 1e-6]
        self.points_m = self.points_m[keep]
        self.vmax_mps = self.vmax_mps[keep]
        seg = np.diff(self.points_m, axis=0)
        self.s_m = np.r_[0.0, np.cumsum(np.linalg.norm(seg, axis=1))]
        # heading at the vertices: mean direction of the two segments meeting there
        seg_h = np.arctan2(seg[:, 1], seg[:, 0])
        vh = np.empty(len(self.points_m))
        vh[0], vh[-1] = seg_h[0], seg_h[-1]
        if len(vh) > 2:
            vh[1:-1] = np.arctan2(np.sin(seg_h[:-1]) + np.sin(seg_h[1:]), np.cos(seg_h[:-1]) + np.cos(seg_h[1:]))
        self.heading_rad = vh

    @property
    def length_m(self) -> float:
        return float(self.s_m[-1])


@dataclass
class Scene:
    """The static world. Street ``i`` along y sits at ``xs_m[i]``; street ``j`` along x at ``ys_m[j]``.

    Laser primitives (world frame, at scan height): segments ``seg_p0_m``/``seg_p1_m`` (M, 2) with
    ``seg_kind``; circles ``circ_c_m`` (K, 2), ``circ_r_m`` with ``circ_kind`` and ``circ_jitter``
    (vegetation: moved and thinned a little every scan).
    Camera objects: ``buildings`` (B, 8) rows [cx, cy, yaw, length, depth, height, style, shade],
    ``building_rgb`` (B, 3), ``walls`` rows [x0, y0, x1, y1, height], ``trees`` rows [x, y,
    trunk_r, trunk_h, crown_r], ``poles`` rows [x, y, r, h], ``bushes`` rows [x, y, r, h],
    ``parked`` rows [x, y, yaw, length, width, height] with ``parked_rgb``; ground polygons in
    ``ground`` as (kind, (n, 2) array) with kind in {"road", "sidewalk", "lawn", "zebra", "mark"}.
    """

    xs_m: np.ndarray
    ys_m: np.ndarray
    lane_w_x: np.ndarray  # per street along y (at xs), lane width
    lane_w_y: np.ndarray
    hw_x: np.ndarray  # road half width of street at xs[i]
    hw_y: np.ndarray
    sw_x: np.ndarray  # sidewalk width of street at xs[i]
    sw_y: np.ndarray
    light_cycle_s: np.ndarray  # (nx, ny)
    light_green_s: np.ndarray
    light_offset_s: np.ndarray
    has_light: np.ndarray  # (nx, ny) bool: signalised; others are give-way (always "green")
    seg_p0_m: np.ndarray
    seg_p1_m: np.ndarray
    seg_kind: np.ndarray
    circ_c_m: np.ndarray
    circ_r_m: np.ndarray
    circ_kind: np.ndarray
    circ_jitter: np.ndarray
    buildings: np.ndarray
    building_rgb: np.ndarray
    walls: np.ndarray
    trees: np.ndarray
    tree_rgb: np.ndarray
    poles: np.ndarray
    bushes: np.ndarray
    bush_rgb: np.ndarray
    parked: np.ndarray
    parked_rgb: np.ndarray
    ground: list[tuple[str, np.ndarray]]
    _cell_cache: dict = field(default_factory=dict, repr=False)

    @property
    def nx(self) -> int:
        return len(self.xs_m)

    @property
    def ny(self) -> int:
        return len(self.ys_m)

    # ----------------------------------------------------------------- geometry of the network
    def node_xy(self, i: int, j: int) -> np.ndarray:
        return np.array([self.xs_m[i], self.ys_m[j]])

    def _street_params(self, i: int, j: int, d: int) -> tuple[float, float, float]:
        """(lane width, half width, sidewalk width) of the street carrying direction ``d`` at node."""
        if d % 2 == 0:  # moving along x: on the street at ys[j]
            return float(self.lane_w_y[j]), float(self.hw_y[j]), float(self.sw_y[j])
        return float(self.lane_w_x[i]), float(self.hw_x[i]), float(self.sw_x[i])

    def _cross_params(self, i: int, j: int, d: int) -> tuple[float, float]:
        """(half width, sidewalk width) of the street crossed at node (i, j) when moving along d."""
        if d % 2 == 0:
            return float(self.hw_x[i]), float(self.sw_x[i])
        return float(self.hw_y[j]), float(self.sw_y[j])

    def stop_distance_m(self, i: int, j: int, d: int) -> float:
        hw, sw = self._cross_params(i, j, d)
        return hw + sw + 0.6

    def has_node(self, i: int, j: int) -> bool:
        return 0 <= i < self.nx and 0 <= j < self.ny

    def light_green(self, t_s: float, axis: np.ndarray, node: np.ndarray) -> np.ndarray:
        """(k,) bool: the light at flat node index ``node`` shows green for ``axis`` at ``t_s``."""
        cyc = self.light_cycle_s.ravel()[node]
        g = self.light_green_s.ravel()[node]
        ph = (t_s + self.light_offset_s.ravel()[node]) % cyc
        green_x = ph < g
        green_y = (ph >= g + 2.0) & (ph < 2.0 * g + 2.0)
        return np.where(axis == 0, green_x, green_y) | ~self.has_light.ravel()[node]

    # --------------------------------------------------------------------------- vehicle routes
    def vehicle_route(self, rng: np.random.Generator, i: int, j: int, d: int, frac: float,
                      lateral: str, length_m: float, turn_points: int = 10) -> Route:
        """A route starting on the lane leaving node (i, j) in direction ``d`` at ``frac`` of the
        edge, following random turns. ``lateral``: "lane" (centre of the lane) or "curb" (a
        bicycle's line near the curb). A turn is a quadratic Bezier sampled at ``turn_points``
        (the ego's route is sampled densely so that its heading follows the path's tangent)."""
        pts: list[np.ndarray] = []
        vmax: list[float] = []
        stop_s: list[float] = []
        stop_node: list[int] = []
        stop_axis: list[int] = []
        total = 0.0

        def offset(ii: int, jj: int, dd: int) -> np.ndarray:
            lw, _, _ = self._street_params(ii, jj, dd)
            o = lw / 2.0 if lateral == "lane" else lw - 0.75
            return left_normal(DIRS[dd]) * o

        def exit_point(ii, jj, dd):
            return self.node_xy(ii, jj) + DIRS[dd] * self.stop_distance_m(ii, jj, dd) + offset(ii, jj, dd)

        def approach_point(ii, jj, dd):
            return self.node_xy(ii, jj) - DIRS[dd] * self.stop_distance_m(ii, jj, dd) + offset(ii, jj, dd)

        a = exit_point(i, j, d)
        ni, nj = i + int(DIRS[d][0]), j + int(DIRS[d][1])
        b = approach_point(ni, nj, d)
        start = a + frac * (b - a)
        pts += [start, b]
        vmax += [np.inf, np.inf]
        total = float(np.linalg.norm(b - start))
        ci, cj, cd = ni, nj, d
        while total < length_m:
            stop_s.append(total)
            stop_node.append(ci * self.ny + cj)
            stop_axis.append(cd % 2)
            options, weights = [], []
            for nd, w in ((cd, 0.55), ((cd + 1) % 4, 0.225), ((cd + 3) % 4, 0.225)):
                ti, tj = ci + int(DIRS[nd][0]), cj + int(DIRS[nd][1])
                if self.has_node(ti, tj):
                    options.append(nd)
                    weights.append(w)
            if not options:
                nd = (cd + 2) % 4
            else:
                wv = np.array(weights)
                nd = options[int(rng.choice(len(options), p=wv / wv.sum()))]
            a_pt = approach_point(ci, cj, cd)
            e_pt = exit_point(ci, cj, nd)
            if nd == cd:
                conn = [e_pt]
                cv = [np.inf]
            else:
                # control point: where the incoming and outgoing lane lines meet
                d_in, d_out = DIRS[cd], DIRS[nd]
                m = np.column_stack([d_in, -d_out])
                if abs(np.linalg.det(m)) < 1e-9:  # U-turn
                    ctrl = self.node_xy(ci, cj)
                else:
                    tt = np.linalg.solve(m, e_pt - a_pt)
                    ctrl = a_pt + d_in * tt[0]
                u = np.linspace(0, 1, turn_points)[1:, None]
                conn = list((1 - u) ** 2 * a_pt + 2 * u * (1 - u) * ctrl + u ** 2 * e_pt)
                radius = max(3.0, 0.5 * (np.linalg.norm(ctrl - a_pt) + np.linalg.norm(e_pt - ctrl)))
                cv = [float(np.sqrt(2.2 * radius))] * len(conn)
                vmax[-1] = cv[0]
            seg = np.vstack([pts[-1], *conn])
            total += float(np.linalg.norm(np.diff(seg, axis=0), axis=1).sum())
            pts += conn
            vmax += cv
            ci, cj = ci + int(DIRS[nd][0]), cj + int(DIRS[nd][1])
            nxt = approach_point(ci, cj, nd)
            total += float(np.linalg.norm(nxt - pts[-1]))
            pts.append(nxt)
            vmax.append(np.inf)
            cd = nd
        return Route(np.array(pts), np.array(vmax), np.array(stop_s), np.array(stop_node, dtype=np.int64),
                     np.array(stop_axis, dtype=np.int64))

    def random_lane_start(self, rng: np.random.Generator) -> tuple[int, int, int, float]:
        """A random directed edge (i, j, d) and a fraction along it."""
        while True:
            i, j, d = int(rng.integers(self.nx)), int(rng.integers(self.ny)), int(rng.integers(4))
            if self.has_node(i + int(DIRS[d][0]), j + int(DIRS[d][1])):
                return i, j, d, float(rng.uniform(0.05, 0.9))

    def lane_start_xy(self, i: int, j: int, d: int, frac: float) -> np.ndarray:
        a = self.node_xy(i, j) + DIRS[d] * self.stop_distance_m(i, j, d)
        ni, nj = i + int(DIRS[d][0]), j + int(DIRS[d][1])
        b = self.node_xy(ni, nj) - DIRS[d] * self.stop_distance_m(ni, nj, d)
        lw, _, _ = self._street_params(i, j, d)
        return a + frac * (b - a) + left_normal(DIRS[d]) * lw / 2

    # ------------------------------------------------------------------------ pedestrian routes
    def corner_xy(self, i: int, j: int, q: int) -> np.ndarray:
        """Sidewalk corner ``q`` (0 NE, 1 NW, 2 SW, 3 SE) around node (i, j), on the sidewalk centre."""
        sx = 1.0 if q in (0, 3) else -1.0
        sy = 1.0 if q in (0, 1) else -1.0
        return self.node_xy(i, j) + np.array([sx * (self.hw_x[i] + self.sw_x[i] / 2),
                                               sy * (self.hw_y[j] + self.sw_y[j] / 2)])

    def _ped_neighbours(self, i: int, j: int, q: int) -> list[tuple[int, int, int, int]]:
        """Neighbouring sidewalk corners: (i, j, q, go_axis) with go_axis -1 for sidewalk edges,
        else the traffic axis whose green lets the pedestrian cross."""
        out = []
        # along the sidewalks
        east = {0: 1, 3: 2}
        west = {1: 0, 2: 3}
        north = {0: 3, 1: 2}
        south = {3: 0, 2: 1}
        if q in east and self.has_node(i + 1, j):
            out.append((i + 1, j, east[q], -1))
        if q in west and self.has_node(i - 1, j):
            out.append((i - 1, j, west[q], -1))
        if q in north and self.has_node(i, j + 1):
            out.append((i, j + 1, north[q], -1))
        if q in south and self.has_node(i, j - 1):
            out.append((i, j - 1, south[q], -1))
        # crossings at this node: NE-NW and SE-SW cross the street along y (go when x is green)
        horiz = {0: 1, 1: 0, 2: 3, 3: 2}
        vert = {0: 3, 3: 0, 1: 2, 2: 1}
        out.append((i, j, horiz[q], 0))
        out.append((i, j, vert[q], 1))
        return out

    def pedestrian_route(self, rng: np.random.Generator, i: int, j: int, q: int, lateral_m: float,
                         length_m: float, p_cross: float = 0.45) -> Route:
        """A walk from sidewalk corner (i, j, q) over sidewalks and crossings; ``lateral_m`` is the
        walker's offset to the left of the sidewalk centre."""
        pts: list[np.ndarray] = []
        stop_s: list[float] = []
        stop_node: list[int] = []
        stop_axis: list[int] = []
        total = 0.0
        prev = None
        cur = (i, j, q)
        while total < length_m:
            nbrs = self._ped_neighbours(*cur)
            w = np.array([p_cross if n[3] >= 0 else 1.0 for n in nbrs])
            if prev is not None:
                w = np.array([0.0 if n[:3] == prev else wi for n, wi in zip(nbrs, w, strict=True)])
            if w.sum() <= 0:
                w = np.ones(len(nbrs))
            nxt = nbrs[int(rng.choice(len(nbrs), p=w / w.sum()))]
            p0 = self.corner_xy(*cur)
            p1 = self.corner_xy(*nxt[:3])
            d = p1 - p0
            ln = float(np.linalg.norm(d))
            if ln < 1e-6:
                prev, cur = cur, nxt[:3]
                continue
            n = left_normal(d / ln) * lateral_m
            if pts:
                total += float(np.linalg.norm(p0 + n - pts[-1]))
            if nxt[3] >= 0:
                ci, cj = cur[0], cur[1]
                sw = self.sw_x[ci] if nxt[3] == 0 else self.sw_y[cj]
                stop_s.append(total + max(0.0, float(sw) / 2 - 0.4))
                stop_node.append(ci * self.ny + cj)
                stop_axis.append(nxt[3])
            pts.append(p0 + n)
            pts.append(p1 + n)
            total += ln
            prev, cur = cur, nxt[:3]
        r = Route(np.array(pts), np.full(len(pts), np.inf), np.array(stop_s),
                  np.array(stop_node, dtype=np.int64), np.array(stop_axis, dtype=np.int64))
        return r

    # ------------------------------------------------------------------------- laser culling
    def laser_primitives_near(self, xy: np.ndarray, radius_m: float) -> tuple[np.ndarray, np.ndarray]:
        """Indices of static segments and circles that may lie within ``radius_m`` of ``xy``,
        cached per 16 m cell (a superset: the cell's corners are covered)."""
        cell = 16.0
        key = (int(np.floor(xy[0] / cell)), int(np.floor(xy[1] / cell)), float(radius_m))
        hit = self._cell_cache.get(key)
        if hit is not None:
            return hit
        centre = (np.array(key[:2], dtype=np.float64) + 0.5) * cell
        reach = radius_m + cell * 0.7072
        mid = 0.5 * (self.seg_p0_m + self.seg_p1_m)
        half = 0.5 * np.linalg.norm(self.seg_p1_m - self.seg_p0_m, axis=1)
        si = np.flatnonzero(np.linalg.norm(mid - centre, axis=1) <= reach + half)
        ci = np.flatnonzero(np.linalg.norm(self.circ_c_m - centre, axis=1) <= reach + self.circ_r_m + 0.2)
        self._cell_cache[key] = (si, ci)
        return si, ci


# ================================================================================ generation
def _rect_corners(cx, cy, yaw, length, width) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    hl, hw = length / 2, width / 2
    loc = np.array([[hl, hw], [-hl, hw], [-hl, -hw], [hl, -hw]])
    return loc @ np.array([[c, s], [-s, c]]) + np.array([cx, cy])


def _split_segments(p0: np.ndarray, p1: np.ndarray, max_len: float) -> tuple[np.ndarray, np.ndarray]:
    """Cut segments longer than ``max_len`` into equal pieces (keeps the laser culling tight)."""
    ln = np.linalg.norm(p1 - p0, axis=1)
    k = np.maximum(1, np.ceil(ln / max_len)).astype(int)
    idx = np.repeat(np.arange(len(p0)), k)
    part = np.arange(k.sum()) - np.repeat(np.cumsum(k) - k, k)
    f0 = (part / k[idx])[:, None]
    f1 = ((part + 1) / k[idx])[:, None]
    d = (p1 - p0)[idx]
    return p0[idx] + f0 * d, p0[idx] + f1 * d


BUILDING_PALETTE = np.array([
    [196, 180, 160], [170, 120, 95], [150, 150, 155], [210, 205, 195], [185, 160, 120],
    [130, 95, 80], [220, 215, 200], [160, 170, 175], [120, 110, 105], [200, 190, 170],
    [175, 135, 110], [140, 150, 165]], dtype=np.float64)
CAR_PALETTE = np.array([
    [235, 235, 235], [190, 192, 196], [40, 40, 45], [110, 112, 118], [160, 25, 30],
    [30, 60, 140], [20, 30, 70], [40, 90, 60], [210, 180, 40], [120, 80, 50],
    [200, 90, 30], [90, 140, 190]], dtype=np.float64)
CAR_PALETTE_P = np.array([0.2, 0.17, 0.15, 0.13, 0.07, 0.07, 0.05, 0.04, 0.03, 0.03, 0.03, 0.03])


def car_colour(rng: np.random.Generator) -> np.ndarray:
    c = CAR_PALETTE[rng.choice(len(CAR_PALETTE), p=CAR_PALETTE_P / CAR_PALETTE_P.sum())]
    return np.clip(c * rng.uniform(0.88, 1.1) + rng.normal(0, 6, 3), 0, 255)


def make_scene(rng: np.random.Generator, n_streets: int = 6, block_m: tuple[float, float] = (70.0, 140.0),
               parked_density: float = 0.6, tree_density: float = 0.6) -> Scene:
    """A seeded campus: ``n_streets`` streets each way, blocks of ``block_m`` metres."""
    nx = ny = n_streets
    xs = np.r_[0.0, np.cumsum(rng.uniform(*block_m, nx - 1))]
    ys = np.r_[0.0, np.cumsum(rng.uniform(*block_m, ny - 1))]
    lane_x, lane_y = rng.uniform(3.2, 3.7, nx), rng.uniform(3.2, 3.7, ny)
    park_x, park_y = rng.random(nx) < 0.6, rng.random(ny) < 0.6
    hw_x = lane_x + 2.3 * park_x
    hw_y = lane_y + 2.3 * park_y
    sw_x, sw_y = rng.uniform(2.5, 4.5, nx), rng.uniform(2.5, 4.5, ny)
    cyc_g = rng.uniform(12.0, 28.0, (nx, ny))
    light_cycle = 2 * cyc_g + 4.0
    light_offset = rng.uniform(0, 100.0, (nx, ny))
    has_light = rng.random((nx, ny)) < 0.4

    seg0: list[np.ndarray] = []
    seg1: list[np.ndarray] = []
    segk: list[np.ndarray] = []
    circ_c: list[np.ndarray] = []
    circ_r: list[np.ndarray] = []
    circ_k: list[np.ndarray] = []
    circ_j: list[np.ndarray] = []
    buildings, brgb, walls, trees, trgb, poles, bushes, bushrgb, parked, prgb = ([] for _ in range(10))
    ground: list[tuple[str, np.ndarray]] = []

    def add_rect_segments(corners: np.ndarray, kind: int) -> None:
        seg0.append(corners)
        seg1.append(np.roll(corners, -1, axis=0))
        segk.append(np.full(len(corners), kind))

    def add_bush(c: np.ndarray, r: float, h: float) -> None:
        bushes.append([c[0], c[1], r, h])
        bushrgb.append(np.clip(np.array([55, 95, 45]) * rng.uniform(0.7, 1.25) + rng.normal(0, 8, 3), 0, 255))
        if h < 0.75:
            return
        n = int(np.clip(r * 12, 5, 16))
        ang = rng.uniform(0, 2 * np.pi, n)
        rad = r * np.sqrt(rng.uniform(0.35, 1.0, n))
        circ_c.append(c + np.column_stack([np.cos(ang), np.sin(ang)]) * rad[:, None])
        circ_r.append(rng.uniform(0.06, 0.2, n))
        circ_k.append(np.full(n, K_BUSH))
        circ_j.append(np.ones(n, dtype=bool))

    # blocks, one ring beyond the grid so that the border streets have facades too
    edges_x = np.r_[xs[0] - 70.0, xs, xs[-1] + 70.0]
    edges_y = np.r_[ys[0] - 70.0, ys, ys[-1] + 70.0]
    hwx_e = np.r_[0.0, hw_x, 0.0]
    hwy_e = np.r_[0.0, hw_y, 0.0]
    swx_e = np.r_[0.0, sw_x, 0.0]
    swy_e = np.r_[0.0, sw_y, 0.0]
    for bi in range(nx + 1):
        for bj in range(ny + 1):
            x0 = edges_x[bi] + hwx_e[bi] + swx_e[bi]
            x1 = edges_x[bi + 1] - hwx_e[bi + 1] - swx_e[bi + 1]
            y0 = edges_y[bj] + hwy_e[bj] + swy_e[bj]
            y1 = edges_y[bj + 1] - hwy_e[bj + 1] - swy_e[bj + 1]
            if x1 - x0 < 10 or y1 - y0 < 10:
                continue
            ground.append(("lawn", np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]])))
            # four sides: (start, end, inward normal)
            sides = [
                (np.array([x0, y0]), np.array([x1, y0]), np.array([0.0, 1.0]), bj > 0),
                (np.array([x1, y0]), np.array([x1, y1]), np.array([-1.0, 0.0]), bi < nx),
                (np.array([x1, y1]), np.array([x0, y1]), np.array([0.0, -1.0]), bj < ny),
                (np.array([x0, y1]), np.array([x0, y0]), np.array([1.0, 0.0]), bi > 0),
            ]
            half_depth = 0.5 * min(x1 - x0, y1 - y0)
            for p_start, p_end, inward, faces_street in sides:
                if not faces_street:
                    continue
                along = p_end - p_start
                side_len = float(np.linalg.norm(along))
                u = along / side_len
                cur = rng.uniform(0.0, 8.0)
                while cur < side_len - 6.0:
                    r = rng.random()
                    if r < 0.62:  # building
                        ln = min(rng.uniform(12.0, 55.0), side_len - cur)
                        if ln < 6.0:
                            break
                        setback = rng.choice([rng.uniform(0.0, 1.5), rng.uniform(2.0, 9.0)])
                        depth = min(rng.uniform(10.0, 28.0), half_depth - setback - 1.0)
                        if depth > 4.0:
                            c = p_start + u * (cur + ln / 2) + inward * (setback + depth / 2)
                            yaw = float(np.arctan2(u[1], u[0]))
                            h = float(rng.choice([rng.uniform(5.0, 10.0), rng.uniform(10.0, 24.0)]))
                            buildings.append([c[0], c[1], yaw, ln, depth, h, int(rng.integers(4)),
                                              rng.uniform(0.8, 1.1)])
                            brgb.append(np.clip(BUILDING_PALETTE[rng.integers(len(BUILDING_PALETTE))]
                                                * rng.uniform(0.85, 1.12), 0, 255))
                            add_rect_segments(_rect_corners(c[0], c[1], yaw, ln, depth), K_BUILDING)
                            if setback > 3.0 and rng.random() < 0.6:
                                nb = int(rng.integers(1, 4))
                                for _ in range(nb):
                                    bc = p_start + u * (cur + rng.uniform(1, ln - 1)) + inward * rng.uniform(0.8, setback - 0.8)
                                    add_bush(bc, rng.uniform(0.35, 1.0), rng.uniform(0.5, 1.5))
                        cur += ln
                    elif r < 0.75:  # wall or fence along the sidewalk
                        ln = min(rng.uniform(6.0, 30.0), side_len - cur)
                        a = p_start + u * cur + inward * 0.3
                        b = p_start + u * (cur + ln) + inward * 0.3
                        h = rng.uniform(0.9, 2.2)
                        walls.append([a[0], a[1], b[0], b[1], h])
                        seg0.append(a[None])
                        seg1.append(b[None])
                        segk.append(np.array([K_WALL]))
                        cur += ln
                    elif r < 0.85:  # hedge
                        ln = min(rng.uniform(5.0, 20.0), side_len - cur)
                        n = max(2, int(ln / 1.2))
                        for k in range(n):
                            bc = p_start + u * (cur + (k + 0.5) * ln / n) + inward * rng.uniform(0.6, 1.2)
                            add_bush(bc, rng.uniform(0.45, 0.8), rng.uniform(0.8, 1.4))
                        cur += ln
                    else:  # open gap (lawn, path, car park entrance)
                        cur += rng.uniform(4.0, 20.0)
            # an inner building so that gaps show something behind
            if x1 - x0 > 60 and y1 - y0 > 60:
                ln, dp = (x1 - x0) - rng.uniform(40, 56), (y1 - y0) - rng.uniform(40, 56)
                if ln > 8 and dp > 8:
                    c = np.array([(x0 + x1) / 2, (y0 + y1) / 2]) + rng.uniform(-3, 3, 2)
                    buildings.append([c[0], c[1], 0.0, ln, dp, rng.uniform(8, 30), int(rng.integers(4)),
                                      rng.uniform(0.8, 1.1)])
                    brgb.append(np.clip(BUILDING_PALETTE[rng.integers(len(BUILDING_PALETTE))], 0, 255))
                    add_rect_segments(_rect_corners(c[0], c[1], 0.0, ln, dp), K_BUILDING)

    # streets: roads, sidewalks, markings, trees, poles, parked cars
    x_lo, x_hi = xs[0] - 70.0, xs[-1] + 70.0
    y_lo, y_hi = ys[0] - 70.0, ys[-1] + 70.0
    for axis in (0, 1):  # 0: streets along y at xs; 1: streets along x at ys
        cs = xs if axis == 0 else ys
        others = ys if axis == 0 else xs
        lanes = lane_x if axis == 0 else lane_y
        hws = hw_x if axis == 0 else hw_y
        sws = sw_x if axis == 0 else sw_y
        parks = park_x if axis == 0 else park_y
        o_hw = hw_y if axis == 0 else hw_x
        o_sw = sw_y if axis == 0 else sw_x
        lo, hi = (y_lo, y_hi) if axis == 0 else (x_lo, x_hi)

        def P(along, across, c0, _axis=axis):  # noqa: N802
            return np.array([c0 + across, along]) if _axis == 0 else np.array([along, c0 + across])

        for k, c0 in enumerate(cs):
            hw, sw, lw = hws[k], sws[k], lanes[k]
            # ground polygons in pieces of <= 20 m so that the camera can clip them cheaply
            stops = np.r_[lo, others, hi]
            for a0, a1 in zip(stops[:-1], stops[1:], strict=True):
                for q0 in np.arange(a0, a1, 20.0):
                    q1 = min(q0 + 20.0, a1)
                    ground.append(("road", np.array([P(q0, -hw, c0), P(q1, -hw, c0), P(q1, hw, c0), P(q0, hw, c0)])))
                    for sgn in (-1, 1):
                        ground.append(("sidewalk", np.array([P(q0, sgn * hw, c0), P(q1, sgn * hw, c0),
                                                             P(q1, sgn * (hw + sw), c0), P(q0, sgn * (hw + sw), c0)])))
            # centre line dashes and crossings between intersections
            for m in range(len(others) + 1):
                a0 = stops[m] + (o_hw[m - 1] + o_sw[m - 1] + 1.0 if m > 0 else 0.0)
                a1 = stops[m + 1] - (o_hw[m] + o_sw[m] + 1.0 if m < len(others) else 0.0)
                for q0 in np.arange(a0 + 1.0, a1 - 3.0, 9.0):
                    ground.append(("mark", np.array([P(q0, -0.07, c0), P(q0 + 3.0, -0.07, c0),
                                                     P(q0 + 3.0, 0.07, c0), P(q0, 0.07, c0)])))
            for m, oc in enumerate(others):
                for sgn in (-1, 1):
                    mid = oc + sgn * (o_hw[m] + o_sw[m] / 2)
                    for q in np.arange(-hw + 0.3, hw - 0.3, 1.0):
                        ground.append(("zebra", np.array([P(mid - 1.4, q, c0), P(mid + 1.4, q, c0),
                                                          P(mid + 1.4, q + 0.5, c0), P(mid - 1.4, q + 0.5, c0)])))
            # street furniture per side
            for side in (-1, 1):
                has_trees = rng.random() < tree_density
                for m in range(len(others) + 1):
                    a0 = stops[m] + (o_hw[m - 1] + o_sw[m - 1] + 4.0 if m > 0 else 5.0)
                    a1 = stops[m + 1] - (o_hw[m] + o_sw[m] + 4.0 if m < len(others) else 5.0)
                    if a1 - a0 < 5:
                        continue
                    if has_trees:
                        sp = rng.uniform(7.0, 14.0)
                        for q in np.arange(a0 + rng.uniform(0, sp), a1, sp):
                            p = P(q + rng.normal(0, 0.6), side * (hw + rng.uniform(0.6, 1.0)), c0)
                            r = rng.uniform(0.1, 0.28)
                            trees.append([p[0], p[1], r, rng.uniform(1.8, 3.2), rng.uniform(1.8, 3.8)])
                            trgb.append(np.clip(np.array([50, 100, 40]) * rng.uniform(0.7, 1.3) + rng.normal(0, 10, 3), 0, 255))
                            circ_c.append(p[None])
                            circ_r.append(np.array([r]))
                            circ_k.append(np.array([K_TRUNK]))
                            circ_j.append(np.array([False]))
                    sp = rng.uniform(22.0, 40.0)
                    for q in np.arange(a0 + rng.uniform(0, sp), a1, sp):
                        p = P(q, side * (hw + 0.35), c0)
                        r = rng.uniform(0.05, 0.12)
                        poles.append([p[0], p[1], r, rng.uniform(2.5, 8.0)])
                        circ_c.append(p[None])
                        circ_r.append(np.array([r]))
                        circ_k.append(np.array([K_POLE]))
                        circ_j.append(np.array([False]))
                    if parks[k] and m not in (0, len(others)):
                        q = a0 + 4.0
                        while q < a1 - 5.0:
                            ln = rng.uniform(3.8, 5.0)
                            if rng.random() < parked_density:
                                w = rng.uniform(1.7, 1.9)
                                p = P(q + ln / 2, side * (lw + 1.15 + rng.normal(0, 0.1)), c0)
                                yaw = (np.pi / 2 if axis == 0 else 0.0) + rng.normal(0, 0.02) + (np.pi if rng.random() < 0.5 else 0)
                                parked.append([p[0], p[1], yaw, ln, w, rng.uniform(1.4, 1.75)])
                                prgb.append(car_colour(rng))
                                add_rect_segments(car_outline(p[0], p[1], yaw, ln, w), K_PARKED)
                            q += ln + rng.uniform(0.6, 3.0)

    s0, s1 = _split_segments(np.vstack(seg0), np.vstack(seg1), 10.0)
    kinds = np.concatenate(segk)
    ln_orig = np.linalg.norm(np.vstack(seg1) - np.vstack(seg0), axis=1)
    kinds = np.repeat(kinds, np.maximum(1, np.ceil(ln_orig / 10.0)).astype(int))

    def arr(x, width):
        return np.array(x, dtype=np.float64).reshape(-1, width)

    return Scene(
        xs_m=xs, ys_m=ys, lane_w_x=lane_x, lane_w_y=lane_y, hw_x=hw_x, hw_y=hw_y, sw_x=sw_x, sw_y=sw_y,
        light_cycle_s=light_cycle, light_green_s=cyc_g, light_offset_s=light_offset, has_light=has_light,
        seg_p0_m=s0, seg_p1_m=s1, seg_kind=kinds,
        circ_c_m=np.vstack(circ_c), circ_r_m=np.concatenate(circ_r), circ_kind=np.concatenate(circ_k),
        circ_jitter=np.concatenate(circ_j),
        buildings=arr(buildings, 8), building_rgb=arr(brgb, 3), walls=arr(walls, 5), trees=arr(trees, 5),
        tree_rgb=arr(trgb, 3), poles=arr(poles, 4), bushes=arr(bushes, 4), bush_rgb=arr(bushrgb, 3),
        parked=arr(parked, 6), parked_rgb=arr(prgb, 3), ground=ground)


def car_outline(cx: float, cy: float, yaw: float, length: float, width: float) -> np.ndarray:
    """(8, 2) chamfered rectangle of a car body at bumper height (rounded corners)."""
    return car_outlines(np.array([cx]), np.array([cy]), np.array([yaw]), np.array([length]),
                        np.array([width]))[0]


def car_outlines(cx, cy, yaw, length, width) -> np.ndarray:
    """(n, 8, 2) chamfered rectangles, vectorised. The chamfer is 0.3 m front, 0.2 m rear,
    and never more than a sixth of the width."""
    hl, hw = length / 2, width / 2
    cf = np.minimum(0.3, width / 6)
    cr = np.minimum(0.2, width / 6)
    lx = np.stack([hl, hl - cf, -hl + cr, -hl, -hl, -hl + cr, hl - cf, hl], axis=1)
    ly = np.stack([hw - cf, hw, hw, hw - cr, -hw + cr, -hw, -hw, -hw + cf], axis=1)
    c, s = np.cos(yaw)[:, None], np.sin(yaw)[:, None]
    return np.stack([cx[:, None] + c * lx - s * ly, cy[:, None] + s * lx + c * ly], axis=2)
