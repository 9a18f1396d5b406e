"""A pinhole camera rendering the same 3D world as the laser sees: sky, ground (roads,
sidewalks, lawns, crossings, markings), buildings with windows, walls, trees, poles, bushes,
parked and moving cars (body, glass cabin, wheels, lights), pedestrians (legs with gait,
torso, arms, head, varied clothes) and bikes (wheels, frame, rider); sun shading, slow light
changes, sensor noise and JPEG, optional radial distortion, and an optional degradation
(noise or darkness) from a given time on.

Written by hand with OpenCV drawing primitives (painter's algorithm by depth, polygons
clipped at the near plane): a real rasteriser (pyrender, Open3D) needs OpenGL and is far
slower to set up per frame than a few hundred ``cv2.fillConvexPoly`` calls.
"""

from __future__ import annotations

import cv2
import numpy as np

from trackstamp.config import SimConfig
from trackstamp.records import CameraModel, Pose2D, Transform3D
from trackstamp.sim.agents import BIKE, CAR, CRANK_DEV_M, PED, STRIDE_M, Snapshot, Traffic
from trackstamp.sim.scene import Scene

NEAR_M = 0.3
FAR_M = 140.0
BOX_FACES = np.array([[4, 5, 6, 7], [0, 3, 2, 1], [0, 1, 5, 4], [1, 2, 6, 5], [2, 3, 7, 6], [3, 0, 4, 7]])
"""Faces of a box with corners 0-3 at the bottom (front-left, rear-left, rear-right,
front-right) and 4-7 above them: top, bottom, left, rear, right, front."""


def _box_corners(cx, cy, z0, z1, yaw, length, width) -> np.ndarray:
    """(n, 8, 3) corners of boxes (vectorised)."""
    hl, hw = length / 2, width / 2
    lx = np.stack([hl, -hl, -hl, hl], axis=1)
    ly = np.stack([hw, hw, -hw, -hw], axis=1)
    c, s = np.cos(yaw)[:, None], np.sin(yaw)[:, None]
    x = cx[:, None] + c * lx - s * ly
    y = cy[:, None] + s * lx + c * ly
    bot = np.stack([x, y, np.repeat(z0[:, None], 4, axis=1)], axis=2)
    top = np.stack([x, y, np.repeat(z1[:, None], 4, axis=1)], axis=2)
    return np.concatenate([bot, top], axis=1)


class Renderer:
    """Renders RGB images of the world from the ego's camera."""

    def __init__(self, scene: Scene, traffic: Traffic, cfg: SimConfig, base_T_camera: Transform3D,
                 rng: np.random.Generator) -> None:
        self.scene, self.traffic, self.cfg = scene, traffic, cfg
        w, h = int(cfg.camera_width_px), int(cfg.camera_height_px)
        self.W, self.H = w, h
        f = (w / 2) / np.tan(np.deg2rad(cfg.camera_hfov_deg) / 2)
        self.K = np.array([[f, 0.0, (w - 1) / 2], [0.0, f, (h - 1) / 2], [0.0, 0.0, 1.0]])
        d = np.array([cfg.camera_k1, cfg.camera_k2, 0.0, 0.0, 0.0])
        self.camera_model = CameraModel(w, h, self.K, d)
        self.base_T_camera = base_T_camera
        self.cam_T_base = base_T_camera.inverse().matrix
        self.rng = rng
        # per-log look: sun, sky, light level, ground colours
        az = rng.uniform(0, 2 * np.pi)
        el = rng.uniform(np.deg2rad(20), np.deg2rad(65))
        self.sun = np.array([np.cos(az) * np.cos(el), np.sin(az) * np.cos(el), np.sin(el)])
        self.ambient = rng.uniform(0.45, 0.65)
        self.overcast = rng.random() < 0.3
        self.level = rng.uniform(0.85, 1.12)
        self.light_phase = rng.uniform(0, 2 * np.pi)
        zen = np.array([70, 120, 200]) if not self.overcast else np.array([150, 155, 165])
        hor = np.array([200, 215, 230]) if not self.overcast else np.array([200, 202, 205])
        self.sky_zenith = zen * rng.uniform(0.9, 1.1, 3)
        self.sky_horizon = hor * rng.uniform(0.95, 1.05, 3)
        self.ground_rgb = {
            "lawn": np.array([85, 125, 60]) * rng.uniform(0.85, 1.15, 3),
            "sidewalk": np.array([165, 160, 152]) * rng.uniform(0.9, 1.1),
            "road": np.array([88, 88, 92]) * rng.uniform(0.85, 1.15),
            "zebra": np.array([225, 225, 220]),
            "mark": np.array([220, 215, 200]),
        }
        self._prepare_static()
        # sensor noise tile, read at random offsets (cheaper than fresh noise per frame)
        self.noise_tile = (rng.normal(0.0, 1.0, (h + 64, w + 64, 3))).astype(np.float32)
        self._noise_cache: dict[float, tuple[np.ndarray, np.ndarray]] = {}
        self.noise_seed = int(rng.integers(2**62))
        self._maps = None
        if abs(cfg.camera_k1) > 0 or abs(cfg.camera_k2) > 0:
            uu, vv = np.meshgrid(np.arange(w, dtype=np.float32), np.arange(h, dtype=np.float32))
            pts = np.stack([uu.ravel(), vv.ravel()], axis=1)[:, None, :]
            und = cv2.undistortPoints(pts, self.K, d, P=self.K).reshape(h, w, 2)
            self._maps = (und[..., 0].astype(np.float32), und[..., 1].astype(np.float32))

    # ----------------------------------------------------------------------- static scene
    def _prepare_static(self) -> None:
        sc = self.scene
        b = sc.buildings
        n = len(b)
        corners = _box_corners(b[:, 0], b[:, 1], np.zeros(n), b[:, 5], b[:, 2], b[:, 3], b[:, 4])
        faces, normals, colours, windows, styles = [], [], [], [], []
        for i in range(n):
            for k in (2, 3, 4, 5):
                q = corners[i, BOX_FACES[k]]
                # outward normal of a vertical face
                e = q[1] - q[0]
                nrm = np.array([e[1], -e[0], 0.0])
                nrm /= np.linalg.norm(nrm) + 1e-12
                c = q.mean(axis=0)
                if np.dot(nrm, c[:3] - np.r_[b[i, 0], b[i, 1], c[2]]) < 0:
                    nrm = -nrm
                faces.append(q)
                normals.append(nrm)
                colours.append(sc.building_rgb[i] * b[i, 7])
                windows.append(_window_quads(q, int(b[i, 6]), b[i, 5]))
                styles.append(int(b[i, 6]))
        self.f_quads = np.array(faces)
        self.f_normal = np.array(normals)
        self.f_rgb = np.array(colours)
        self.f_windows = windows
        self.f_style = np.array(styles)
        self.f_centre = self.f_quads.mean(axis=1)
        counts = np.array([len(w) for w in windows], dtype=np.int64)
        self.w_quads = np.concatenate([w for w in windows if len(w)]) if counts.sum() else np.zeros((0, 4, 3))
        self.w_owner = np.repeat(np.arange(len(windows)), counts)
        glass = np.where((self.f_style[self.w_owner] == 1)[:, None], np.array([70.0, 95, 120]),
                         np.array([60.0, 75, 95]))
        self.w_rgb = glass * (0.8 + 0.2 * (self.w_owner % 3))[:, None]
        # ground polygons grouped by kind
        self.ground = {}
        for kind in ("lawn", "sidewalk", "road", "zebra", "mark"):
            polys = [p for k, p in sc.ground if k == kind]
            arr = np.array([np.c_[p, np.zeros(len(p))] for p in polys]) if polys else np.zeros((0, 4, 3))
            self.ground[kind] = (arr, arr.mean(axis=1)[:, :2] if len(arr) else np.zeros((0, 2)))

    # ---------------------------------------------------------------------------- geometry
    def _cam_T_world(self, base: Pose2D) -> np.ndarray:
        c, s = np.cos(base.yaw_rad), np.sin(base.yaw_rad)
        w_T_b = np.array([[c, -s, 0, base.x_m], [s, c, 0, base.y_m], [0, 0, 1, 0], [0, 0, 0, 1.0]])
        b_T_w = np.linalg.inv(w_T_b)
        return self.cam_T_base @ b_T_w

    def project_base(self, p_base: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Pixel coordinates (N, 2) (with the camera's distortion) and depth (N,) of base_link
        points (N, 3)."""
        pc = p_base @ self.cam_T_base[:3, :3].T + self.cam_T_base[:3, 3]
        z = pc[:, 2]
        zs = np.where(np.abs(z) > 1e-9, z, 1e-9)
        x, y = pc[:, 0] / zs, pc[:, 1] / zs
        d = self.camera_model.D
        r2 = x * x + y * y
        radial = 1 + d[0] * r2 + d[1] * r2 * r2
        x, y = x * radial, y * radial
        k = self.K
        return np.column_stack([k[0, 0] * x + k[0, 2], k[1, 1] * y + k[1, 2]]), z

    # ---------------------------------------------------------------------------- drawing
    def render(self, snap: Snapshot, base: Pose2D, t_s: float,
               attrs: dict[str, np.ndarray] | None = None) -> np.ndarray:
        """(H, W, 3) uint8 RGB image at ``t_s`` of the world in ``snap`` seen from ``base``;
        ``attrs`` (see ``agent_looks``) defaults to the looks held by the traffic model."""
        if attrs is None:
            attrs = agent_looks(self.traffic, snap)
        M = self._cam_T_world(base)
        ctx = _Ctx(self, M, t_s)
        # sky gradient and a far-ground band below the horizon
        hv = ctx.horizon_v()
        rows = np.arange(self.H, dtype=np.float64)
        a = np.clip((hv - rows) / max(hv, 1.0), 0.0, 1.0)[:, None]
        sky = (self.sky_horizon[None] * (1 - a) + self.sky_zenith[None] * a) * ctx.light
        ctx.img = img = cv2.resize(np.clip(sky, 0, 255).astype(np.uint8)[:, None, :], (self.W, self.H),
                                   interpolation=cv2.INTER_NEAREST)
        h0 = int(np.clip(np.floor(hv), 0, self.H))
        far = tuple(float(c) for c in np.clip(self.ground_rgb["lawn"] * 0.8 * ctx.light, 0, 255))
        cv2.rectangle(img, (0, h0), (self.W - 1, self.H - 1), far, -1)
        for kind in ("lawn", "sidewalk", "road", "zebra", "mark"):
            ctx.fill_ground(self.ground[kind], self.ground_rgb[kind])
        ctx.add_buildings()
        ctx.add_static_objects()
        ctx.add_agents(snap, attrs)
        ctx.draw_car_queue()
        ctx.flush()
        img = ctx.img
        if self._maps is not None:
            img = cv2.remap(img, self._maps[0], self._maps[1], cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        return self._sensor(img, t_s)

    def _noise_pair(self, sigma: float) -> tuple[np.ndarray, np.ndarray]:
        """The noise tile at ``sigma`` split into its positive and negative parts (uint8), so
        that adding noise is two saturating OpenCV operations."""
        key = round(float(sigma), 3)
        pair = self._noise_cache.get(key)
        if pair is None:
            q = np.round(self.noise_tile * sigma)
            pair = (np.clip(q, 0, 255).astype(np.uint8), np.clip(-q, 0, 255).astype(np.uint8))
            self._noise_cache[key] = pair
        return pair

    def _sensor(self, img: np.ndarray, t_s: float) -> np.ndarray:
        cfg = self.cfg
        frame_rng = np.random.default_rng([self.noise_seed, int(round(t_s * 1000.0))])
        oy, ox = (int(v) for v in frame_rng.integers(0, 64, 2))
        sigma = cfg.image_noise_sigma
        if cfg.degrade_from_s is not None and t_s >= cfg.degrade_from_s:
            if cfg.degrade_kind == "dark":
                img = cv2.convertScaleAbs(img, alpha=max(0.0, 1.0 - cfg.degrade_strength))
                sigma = sigma * 2.0
            else:
                sigma = float(np.hypot(sigma, cfg.degrade_strength * 255.0))
        if sigma <= 0:
            return img
        pos, neg = self._noise_pair(sigma)
        out = cv2.add(img, pos[oy:oy + self.H, ox:ox + self.W])
        return cv2.subtract(out, neg[oy:oy + self.H, ox:ox + self.W])

    def render_jpeg(self, snap: Snapshot, base: Pose2D, t_s: float,
                    attrs: dict[str, np.ndarray] | None = None) -> bytes:
        img = self.render(snap, base, t_s, attrs)
        ok, buf = cv2.imencode(".jpg", cv2.cvtColor(img, cv2.COLOR_RGB2BGR),
                               [int(cv2.IMWRITE_JPEG_QUALITY), int(self.cfg.jpeg_quality)])
        if not ok:  # pragma: no cover - OpenCV always encodes a uint8 image
            raise RuntimeError("JPEG encoding failed")
        return buf.tobytes()


LOOK_FIELDS = ("length", "width", "height", "sub", "hip", "phase0")


def agent_looks(traffic: Traffic, snap: Snapshot) -> dict[str, np.ndarray]:
    """What the renderer needs to know about the agents of ``snap`` (one row per agent):
    sizes, subtype, gait phase, colours. Small, so that frames can be rendered elsewhere."""
    out = {k: traffic.f[k][snap.ids].copy() for k in LOOK_FIELDS}
    out["rgb"] = traffic.rgb[snap.ids].copy()
    return out


def _window_quads(face: np.ndarray, style: int, height: float) -> np.ndarray:
    """(m, 4, 3) window rectangles on a vertical face (world frame)."""
    p0, p1 = face[0], face[1]
    e = p1 - p0
    width = float(np.hypot(e[0], e[1]))
    u = e / max(width, 1e-9)
    floor_h = 3.3
    n_floors = int((height - 1.0) // floor_h)
    if style == 1:  # horizontal bands
        col_w, col_sp = width - 2.0, width
    elif style == 2:  # tall narrow windows
        col_w, col_sp = 0.9, 2.0
    elif style == 3:  # few, wide windows
        col_w, col_sp = 2.4, 5.0
    else:
        col_w, col_sp = 1.4, 3.0
    n_cols = int((width - 1.0) // col_sp) if style != 1 else (1 if width > 3 else 0)
    if n_floors <= 0 or n_cols <= 0:
        return np.zeros((0, 4, 3))
    off = (width - n_cols * col_sp) / 2 + (col_sp - col_w) / 2
    s0 = off + col_sp * np.arange(n_cols)
    win_h = 1.6 if style != 2 else 2.2
    z0 = 1.0 + floor_h * np.arange(n_floors)
    S0, Z0 = np.meshgrid(s0, z0)
    S0, Z0 = S0.ravel(), Z0.ravel()
    out = np.empty((len(S0), 4, 3))
    nrm = np.array([u[1], -u[0], 0.0]) * 0.02
    for k, (ds, dz) in enumerate(((0, 0), (col_w, 0), (col_w, win_h), (0, win_h))):
        out[:, k, :2] = p0[:2] + u[:2] * (S0[:, None] + ds)
        out[:, k, 2] = Z0 + dz
    out[:, :, :2] += nrm[:2]
    return out


class _Ctx:
    """One frame being drawn: projection, the painter's list, flushing."""

    def __init__(self, r: Renderer, M: np.ndarray, t_s: float) -> None:
        self.r = r
        self.M = M
        self.R, self.T = M[:3, :3], M[:3, 3]
        self.cam_w = -self.R.T @ self.T  # camera centre in the world
        self.fwd_w = self.R.T @ np.array([0.0, 0.0, 1.0])
        self.K = r.K
        self.f = r.K[0, 0]
        self.W, self.H = r.W, r.H
        self.img = np.empty((r.H, r.W, 3), dtype=np.uint8)
        self.items: list[tuple] = []
        self.car_queue: list[tuple] = []
        self.seq = 0
        self.light = r.level * (1.0 + 0.06 * np.sin(2 * np.pi * t_s / 75.0 + r.light_phase))
        kx = 8.0 * (r.W / 2) / r.K[0, 0]
        ky = 8.0 * (r.H / 2) / r.K[1, 1]
        # clip planes a x + b y + c z + d >= 0: near, right, left, bottom, top (8x the view)
        self.planes = np.array([[0, 0, 1, -NEAR_M], [-1, 0, kx, 0], [1, 0, kx, 0], [0, -1, ky, 0], [0, 1, ky, 0]],
                               dtype=np.float64)

    def horizon_v(self) -> float:
        d = self.fwd_w.copy()
        d[2] = 0.0
        d /= np.linalg.norm(d) + 1e-12
        pc = self.R @ d
        if pc[2] <= 1e-6:
            return float(self.H)
        return float(self.K[1, 1] * pc[1] / pc[2] + self.K[1, 2])

    def to_cam(self, p: np.ndarray) -> np.ndarray:
        return p @ self.R.T + self.T

    def proj(self, pc: np.ndarray) -> np.ndarray:
        z = np.maximum(pc[..., 2], 1e-6)
        return np.stack([self.K[0, 0] * pc[..., 0] / z + self.K[0, 2], self.K[1, 1] * pc[..., 1] / z + self.K[1, 2]],
                        axis=-1)

    def shade(self, rgb: np.ndarray, normal: np.ndarray) -> np.ndarray:
        lam = np.maximum(0.0, normal @ self.r.sun)
        return np.clip(rgb * (self.r.ambient + (1 - self.r.ambient) * lam)[..., None] * self.light, 0, 255)

    # ---- polygons
    def _polys_2d(self, q_world: np.ndarray) -> tuple[list[np.ndarray], np.ndarray]:
        """Project (n, k, 3) polygons, clipped to the view frustum (near plane and sides with a
        margin, so that no projected vertex lands absurdly far off the image); returns int32
        pixel polygons (2 fractional bits) and the indices of the polygons kept."""
        if len(q_world) == 0:
            return [], np.zeros(0, dtype=np.int64)
        pc = self.to_cam(q_world)
        vals = pc @ self.planes[:, :3].T + self.planes[:, 3]  # (n, k, 5)
        outside_one = (vals < 0).all(axis=1).any(axis=1)
        inside = (vals >= 0).all(axis=(1, 2))
        out, idx = [], []
        sel = np.flatnonzero(inside)
        if len(sel):
            uv = self.proj(pc[sel])
            u, v = uv[..., 0], uv[..., 1]
            vis = ~((u.max(1) < 0) | (u.min(1) >= self.W) | (v.max(1) < 0) | (v.min(1) >= self.H))
            pix = np.round(uv[vis] * 4).astype(np.int32)
            out.extend(list(pix))
            idx.extend(sel[vis].tolist())
        for i in np.flatnonzero(~inside & ~outside_one):
            poly = _clip_planes(pc[i], self.planes)
            if len(poly) < 3:
                continue
            uv = self.proj(poly)
            if uv[:, 0].max() < 0 or uv[:, 0].min() >= self.W or uv[:, 1].max() < 0 or uv[:, 1].min() >= self.H:
                continue
            out.append(np.round(uv * 4).astype(np.int32))
            idx.append(int(i))
        return out, np.array(idx, dtype=np.int64)

    def fill_ground(self, ground: tuple[np.ndarray, np.ndarray], rgb: np.ndarray) -> None:
        quads, centres = ground
        if len(quads) == 0:
            return
        rel = centres - self.cam_w[:2]
        ahead = rel @ self.fwd_w[:2]
        d2 = np.einsum("ij,ij->i", rel, rel)
        sel = quads[(d2 < FAR_M * FAR_M) & (ahead > -25.0)]
        polys, _ = self._polys_2d(sel)
        if polys:
            col = tuple(float(c) for c in np.clip(rgb * self.light, 0, 255))
            # one call per polygon: a single fillPoly over overlapping polygons (road pieces
            # meeting at intersections) fills by the even-odd rule and leaves holes
            img = self.img
            for p in polys:
                cv2.fillConvexPoly(img, p, col, lineType=cv2.LINE_8, shift=2)

    def add_poly(self, depth: float, poly: np.ndarray, rgb) -> None:
        self.items.append((-depth, self.seq, 0, poly, tuple(float(c) for c in rgb)))
        self.seq += 1

    def add_multi(self, depth: float, polys: list[np.ndarray], rgb) -> None:
        if polys:
            self.items.append((-depth, self.seq, 1, polys, tuple(float(c) for c in rgb)))
            self.seq += 1

    def add_line(self, depth: float, p0, p1, thick: int, rgb) -> None:
        self.items.append((-depth, self.seq, 2, (p0, p1, max(1, thick)), tuple(float(c) for c in rgb)))
        self.seq += 1

    def add_circle(self, depth: float, c, rad: int, rgb) -> None:
        self.items.append((-depth, self.seq, 3, (c, max(1, rad)), tuple(float(c_) for c_ in rgb)))
        self.seq += 1

    def add_ellipse(self, depth: float, c, axes, rgb) -> None:
        self.items.append((-depth, self.seq, 4, (c, axes), tuple(float(c_) for c_ in rgb)))
        self.seq += 1

    def flush(self) -> None:
        img = self.img
        for _, _, kind, geo, col in sorted(self.items, key=lambda it: (it[0], it[1])):
            if kind == 0:
                cv2.fillConvexPoly(img, geo, col, lineType=cv2.LINE_8, shift=2)
            elif kind == 1:
                cv2.fillPoly(img, geo, col, lineType=cv2.LINE_8, shift=2)
            elif kind == 2:
                cv2.line(img, geo[0], geo[1], col, geo[2], lineType=cv2.LINE_8, shift=2)
            elif kind == 3:
                cv2.circle(img, geo[0], geo[1], col, -1, lineType=cv2.LINE_8, shift=2)
            elif kind == 4:
                cv2.ellipse(img, geo[0], geo[1], 0.0, 0.0, 360.0, col, -1, lineType=cv2.LINE_8, shift=2)
            else:
                cv2.polylines(img, [geo[0]], True, col, geo[1], lineType=cv2.LINE_8, shift=2)
        self.items = []

    # ---- vectorised primitives: build arrays, project once, then queue the visible ones
    def polys(self, depth: np.ndarray, quads: np.ndarray, rgb: np.ndarray) -> None:
        """Filled polygons: depths (n,), world polygons (n, k, 3), colours (n, 3)."""
        if len(quads) == 0:
            return
        polys, idx = self._polys_2d(quads)
        if not polys:
            return
        d = (-np.asarray(depth, dtype=np.float64)[idx]).tolist()
        cols = np.clip(np.asarray(rgb, dtype=np.float64)[idx], 0, 255).tolist()
        items, seq = self.items, self.seq
        for p, dd, c in zip(polys, d, cols, strict=True):
            items.append((dd, seq, 0, p, tuple(c)))
            seq += 1
        self.seq = seq

    def capsules(self, depth: np.ndarray, p0: np.ndarray, p1: np.ndarray, radius: np.ndarray,
                 rgb: np.ndarray) -> None:
        """Limbs, trunks, poles, tubes: thick lines with round caps between world points."""
        if len(p0) == 0:
            return
        a, b = self.to_cam(p0), self.to_cam(p1)
        keep = np.ones(len(a), dtype=bool)
        for pl in self.planes:  # clip the segments to the frustum, plane by plane
            va = a @ pl[:3] + pl[3]
            vb = b @ pl[:3] + pl[3]
            keep &= (va >= 0) | (vb >= 0)
            den = np.where(np.abs(va - vb) > 1e-12, va - vb, 1e-12)
            cut = a + (va / den)[:, None] * (b - a)
            a = np.where((va < 0)[:, None], cut, a)
            b = np.where((vb < 0)[:, None], cut, b)
        sel = np.flatnonzero(keep)
        if len(sel) == 0:
            return
        ua, ub = self.proj(a[sel]), self.proj(b[sel])
        zc = 0.5 * (a[sel, 2] + b[sel, 2])
        thick = np.clip(2 * self.f * radius[sel] / zc, 1, 2000)
        lo = np.minimum(ua, ub) - thick[:, None]
        hi = np.maximum(ua, ub) + thick[:, None]
        vis = (hi[:, 0] >= 0) & (lo[:, 0] < self.W) & (hi[:, 1] >= 0) & (lo[:, 1] < self.H)
        pa = np.round(ua[vis] * 4).astype(np.int64).tolist()
        pb = np.round(ub[vis] * 4).astype(np.int64).tolist()
        th = thick[vis].astype(np.int64).tolist()
        d = (-np.asarray(depth, dtype=np.float64)[sel[vis]]).tolist()
        cols = np.clip(np.asarray(rgb, dtype=np.float64)[sel[vis]], 0, 255).tolist()
        items, seq = self.items, self.seq
        for q0, q1, tk, dd, c in zip(pa, pb, th, d, cols, strict=True):
            items.append((dd, seq, 2, (tuple(q0), tuple(q1), tk), tuple(c)))
            seq += 1
        self.seq = seq

    def spheres(self, depth: np.ndarray, c: np.ndarray, radius: np.ndarray, rgb: np.ndarray,
                height: np.ndarray | None = None) -> None:
        """Heads, crowns, lamps (discs), or ellipses of half-height ``height`` (bushes)."""
        if len(c) == 0:
            return
        pc = self.to_cam(c)
        ok = pc[:, 2] > NEAR_M + radius
        sel = np.flatnonzero(ok)
        if len(sel) == 0:
            return
        uv = self.proj(pc[sel])
        rad = 4 * self.f * radius[sel] / pc[sel, 2]
        rv = rad if height is None else 4 * self.f * height[sel] / pc[sel, 2]
        vis = (uv[:, 0] + rad / 4 >= 0) & (uv[:, 0] - rad / 4 < self.W) & (uv[:, 1] + rv / 4 >= 0) & \
              (uv[:, 1] - rv / 4 < self.H) & (rad < 4e5)
        cen = np.round(uv[vis] * 4).astype(np.int64).tolist()
        ra = np.maximum(1, rad[vis]).astype(np.int64).tolist()
        rb = np.maximum(1, rv[vis]).astype(np.int64).tolist()
        d = (-np.asarray(depth, dtype=np.float64)[sel[vis]]).tolist()
        cols = np.clip(np.asarray(rgb, dtype=np.float64)[sel[vis]], 0, 255).tolist()
        items, seq = self.items, self.seq
        if height is None:
            for q, r_, dd, col in zip(cen, ra, d, cols, strict=True):
                items.append((dd, seq, 3, (tuple(q), r_), tuple(col)))
                seq += 1
        else:
            for q, r_, r2, dd, col in zip(cen, ra, rb, d, cols, strict=True):
                items.append((dd, seq, 4, (tuple(q), (r_, r2)), tuple(col)))
                seq += 1
        self.seq = seq

    def rings(self, depth: np.ndarray, rings: np.ndarray, thick: np.ndarray, rgb: np.ndarray) -> None:
        """Closed outlines (bicycle tyres): (n, k, 3) world points."""
        polys, idx = self._polys_2d(rings)
        if not polys:
            return
        d = (-np.asarray(depth, dtype=np.float64)[idx]).tolist()
        cols = np.clip(np.asarray(rgb, dtype=np.float64)[idx], 0, 255).tolist()
        th = np.asarray(thick)[idx].astype(np.int64).tolist()
        for p, dd, tk, c in zip(polys, d, th, cols, strict=True):
            self.items.append((dd, self.seq, 5, (p, max(1, tk)), tuple(c)))
            self.seq += 1

    def boxes(self, depth: np.ndarray, corners: np.ndarray, face_rgb: np.ndarray) -> None:
        """Boxes (m, 8, 3) with a colour per face (m, 6, 3); back faces culled, sun-shaded."""
        if len(corners) == 0:
            return
        quads = corners[:, BOX_FACES]
        centre = corners.mean(axis=1)
        fc = quads.mean(axis=2)
        nrm = np.cross(quads[:, :, 1] - quads[:, :, 0], quads[:, :, 2] - quads[:, :, 1])
        nrm /= np.linalg.norm(nrm, axis=2, keepdims=True) + 1e-12
        flip = np.einsum("mfi,mfi->mf", nrm, fc - centre[:, None]) < 0
        nrm[flip] *= -1
        vis = np.einsum("mfi,mfi->mf", nrm, self.cam_w[None, None] - fc) > 0
        mi, fi = np.nonzero(vis)
        cols = self.shade(face_rgb[mi, fi], nrm[mi, fi])
        self.polys(np.asarray(depth)[mi], quads[mi, fi], cols)

    def ground_ellipses(self, depth, x, y, yaw, a, b, rgb) -> None:
        ang = np.linspace(0, 2 * np.pi, 9)[:-1]
        c, s = np.cos(yaw)[:, None], np.sin(yaw)[:, None]
        ca, sa = np.cos(ang)[None], np.sin(ang)[None]
        px = x[:, None] + a[:, None] * ca * c - b[:, None] * sa * s
        py = y[:, None] + a[:, None] * ca * s + b[:, None] * sa * c
        pts = np.stack([px, py, np.full_like(px, 0.02)], axis=2)
        self.polys(depth, pts, np.broadcast_to(rgb, (len(x), 3)))

    # ---- scene parts
    def add_buildings(self) -> None:
        r = self.r
        to_cam = r.f_centre - self.cam_w
        dist = np.linalg.norm(to_cam[:, :2], axis=1)
        facing = np.einsum("ij,ij->i", r.f_normal, -to_cam) > 0
        ahead = ((r.f_quads[:, :, :2] - self.cam_w[:2]) @ self.fwd_w[:2]).max(axis=1) > 0
        sel = np.flatnonzero(facing & ahead & (dist < FAR_M + 40))
        if len(sel) == 0:
            return
        q = r.f_quads[sel]
        # painter's depth: the face's nearest point on the ground
        a, b = q[:, 0, :2], q[:, 1, :2]
        e = b - a
        tt = np.clip(np.einsum("ij,ij->i", self.cam_w[:2] - a, e) / np.maximum(np.einsum("ij,ij->i", e, e), 1e-12),
                     0, 1)
        dmin = np.linalg.norm(a + tt[:, None] * e - self.cam_w[:2], axis=1)
        self.polys(dmin + 0.5, q, self.shade(r.f_rgb[sel], r.f_normal[sel]))
        # windows of the faces drawn within 90 m, from one flat array of all windows
        depth_of_face = np.full(len(r.f_quads), np.inf)
        depth_of_face[sel] = dmin
        w_depth = depth_of_face[r.w_owner]
        wsel = np.flatnonzero(w_depth < 90)
        if len(wsel):
            self.polys(w_depth[wsel] + 0.49, r.w_quads[wsel], r.w_rgb[wsel] * self.light)

    def add_static_objects(self) -> None:
        sc = self.r.scene
        light = self.light
        if len(sc.walls):
            w = sc.walls
            near = self._near((w[:, :2] + w[:, 2:4]) / 2, 80)
            if len(near):
                w = w[near]
                z = np.zeros(len(w))
                q = np.stack([np.c_[w[:, 0], w[:, 1], z], np.c_[w[:, 2], w[:, 3], z], np.c_[w[:, 2], w[:, 3], w[:, 4]],
                              np.c_[w[:, 0], w[:, 1], w[:, 4]]], axis=1)
                e = q[:, 1] - q[:, 0]
                nrm = np.c_[e[:, 1], -e[:, 0], z] / (np.linalg.norm(e, axis=1, keepdims=True) + 1e-9)
                flip = np.einsum("ij,ij->i", nrm, self.cam_w - q[:, 0]) < 0
                nrm[flip] *= -1
                base = np.array([150, 140, 130]) * (0.8 + 0.1 * (near % 4))[:, None]
                dd = np.linalg.norm((w[:, :2] + w[:, 2:4]) / 2 - self.cam_w[:2], axis=1)
                self.polys(dd, q, self.shade(base, nrm))
        if len(sc.trees):
            tn = self._near(sc.trees[:, :2], 90)
            t, rgbs = sc.trees[tn], sc.tree_rgb[tn]
            if len(t):
                n = len(t)
                d = np.hypot(t[:, 0] - self.cam_w[0], t[:, 1] - self.cam_w[1])
                z = np.zeros(n)
                self.capsules(d, np.c_[t[:, 0], t[:, 1], z], np.c_[t[:, 0], t[:, 1], t[:, 3]], t[:, 2],
                              np.broadcast_to(np.array([95, 75, 55]) * 0.9 * light, (n, 3)))
                offs = np.array([[0, 0, 0.9, 1.0], [0.35, 0.2, 0.6, 0.75], [-0.3, -0.25, 0.5, 0.7]])
                dim = 0.7 if self.r.overcast else 1.0
                for k, (ox, oy, oz, sc_) in enumerate(offs):
                    c = np.c_[t[:, 0] + ox * t[:, 4], t[:, 1] + oy * t[:, 4], t[:, 3] + oz * t[:, 4]]
                    self.spheres(d - 0.01 * (k + 1), c, t[:, 4] * sc_, rgbs * (0.85 + 0.15 * k) * dim * light)
        if len(sc.poles):
            p = sc.poles[self._near(sc.poles[:, :2], 70)]
            if len(p):
                n = len(p)
                d = np.hypot(p[:, 0] - self.cam_w[0], p[:, 1] - self.cam_w[1])
                self.capsules(d, np.c_[p[:, 0], p[:, 1], np.zeros(n)], np.c_[p[:, 0], p[:, 1], p[:, 3]], p[:, 2],
                              np.broadcast_to(np.array([110, 112, 115]) * light, (n, 3)))
                lamp = p[:, 3] > 4.5
                self.spheres(d[lamp] - 0.01, p[lamp][:, [0, 1, 3]], np.full(int(lamp.sum()), 0.18),
                             np.broadcast_to(np.array([230, 228, 210]) * light, (int(lamp.sum()), 3)))
        if len(sc.bushes):
            idx = self._near(sc.bushes[:, :2], 70)
            b = sc.bushes[idx]
            if len(b):
                d = np.hypot(b[:, 0] - self.cam_w[0], b[:, 1] - self.cam_w[1])
                self.spheres(d, np.c_[b[:, 0], b[:, 1], b[:, 3] / 2], b[:, 2], sc.bush_rgb[idx] * light,
                             height=b[:, 3] / 2)
        if len(sc.parked):
            pk = sc.parked
            near = self._near(pk[:, :2], 90)
            if len(near):
                self.car_queue.append((pk[near, 0], pk[near, 1], pk[near, 2], pk[near, 3], pk[near, 4], pk[near, 5],
                                       sc.parked_rgb[near], np.zeros(len(near), dtype=np.int64)))

    def draw_car_queue(self) -> None:
        """Parked and moving cars in one vectorised call (the per-call overhead dominates)."""
        if self.car_queue:
            parts = list(zip(*self.car_queue, strict=True))
            self._cars(*(np.concatenate(p) for p in parts))
            self.car_queue = []

    def _near(self, xy: np.ndarray, radius: float) -> np.ndarray:
        d = xy - self.cam_w[:2]
        ahead = d @ self.fwd_w[:2]
        dist = np.hypot(d[:, 0], d[:, 1])
        return np.flatnonzero((dist < radius) & (ahead > -3.0))

    def _cars(self, x, y, yaw, length, width, height, rgb, sub) -> None:
        """Cars, vans and trucks: body box, glass cabin (or cab + cargo box), wheels, lights,
        a shadow; all cars at once."""
        n = len(x)
        if n == 0:
            return
        light = self.light
        d = np.hypot(x - self.cam_w[0], y - self.cam_w[1])
        truck, van = sub == 2, sub == 1
        body_top = np.where(truck, 1.1, np.where(van, 0.25 + 0.45 * height, 0.25 + 0.48 * height))
        body = _box_corners(x, y, np.full(n, 0.25), body_top, yaw, length, width)
        cab_len = np.where(truck, np.minimum(2.2, 0.25 * length), np.where(van, 0.8 * length, 0.5 * length))
        cab_shift = np.where(truck, length / 2 - cab_len / 2, np.where(van, 0.05 * length, -0.06 * length))
        c, s = np.cos(yaw), np.sin(yaw)
        cab = _box_corners(x + c * cab_shift, y + s * cab_shift, body_top, np.where(truck, 2.8, height), yaw,
                           cab_len, np.where(truck, width, 0.88 * width))
        cargo_len = np.maximum(0.5, length - cab_len - 0.2)
        ko = length / 2 - cargo_len / 2
        cargo = _box_corners(x - c * ko, y - s * ko, np.full(n, 1.0), height, yaw, cargo_len, width)
        shadow = _box_corners(x, y, np.full(n, 0.02), np.full(n, 0.02), yaw, length * 1.05, width * 1.1)[:, :4]
        self.polys(d + 0.3, shadow, np.broadcast_to(self.r.ground_rgb["road"] * 0.45 * light, (n, 3)))
        body_rgb = np.repeat(rgb[:, None], 6, axis=1)
        self.boxes(d, body, body_rgb)
        glass = np.array([55, 70, 85], dtype=np.float64)
        cab_rgb = body_rgb.copy()
        cab_rgb[~truck, 2:] = glass
        cab_rgb[truck, 5] = glass
        if truck.any():
            cg = np.repeat((np.array([200, 200, 195]) * (0.8 + 0.1 * (np.flatnonzero(truck) % 3))[:, None])[:, None],
                           6, axis=1)
            self.boxes(d[truck] - 0.005, cargo[truck], cg)
        self.boxes(d - 0.01, cab, cab_rgb)
        # wheels on the side facing the camera
        fwd = np.c_[c, s, np.zeros(n)]
        left = np.c_[-s, c, np.zeros(n)]
        side = np.sign(np.einsum("ij,ij->i", left, self.cam_w - np.c_[x, y, np.zeros(n)]))
        side[side == 0] = 1.0
        rw = 0.33
        axles = np.c_[length / 2 - 0.85, -(length / 2 - 0.8)]
        centre = (np.c_[x, y, np.full(n, rw)][:, None] + fwd[:, None] * axles[:, :, None]
                  + (left * (side * (width / 2 + 0.01))[:, None])[:, None])
        ang = np.linspace(0, 2 * np.pi, 11)[:-1]
        up = np.array([0.0, 0.0, 1.0])
        ring = (centre[:, :, None] + np.cos(ang)[None, None, :, None] * fwd[:, None, None] * rw
                + np.sin(ang)[None, None, :, None] * up * rw)
        hub = (centre[:, :, None] + (left * (side * 0.005)[:, None])[:, None, None]
               + np.cos(ang)[None, None, :, None] * fwd[:, None, None] * rw * 0.5
               + np.sin(ang)[None, None, :, None] * up * rw * 0.5)
        # seen from the side the wheels are drawn over the body; seen from nearly in front or
        # behind (grazing side), under it, so only their lower parts show below the bumpers
        to_cam = self.cam_w[None, :2] - np.c_[x, y]
        graze = np.abs(np.einsum("ij,ij->i", left[:, :2], to_cam)) / (np.linalg.norm(to_cam, axis=1) + 1e-9)
        dw = np.repeat(d + np.where(graze < 0.35, 0.05, -0.03), 2)
        self.polys(dw, ring.reshape(-1, 10, 3), np.broadcast_to(np.array([25, 25, 28]) * light, (2 * n, 3)))
        self.polys(dw - 0.001, hub.reshape(-1, 10, 3), np.broadcast_to(np.array([150, 150, 155]) * light, (2 * n, 3)))
        # lights: two on the front face (white), two on the rear (red)
        quads, cols, deps = [], [], []
        for (ia, ib), col, sgn in (((3, 0), (235, 235, 220), 1.0), ((1, 2), (200, 30, 30), -1.0)):
            nrm = fwd * sgn
            facing = np.einsum("ij,ij->i", nrm, self.cam_w - (body[:, ia] + body[:, ib]) / 2) > 0
            if not facing.any():
                continue
            p0, e = body[facing, ia], body[facing, ib] - body[facing, ia]
            z0 = body_top[facing] - 0.22
            for t0 in (0.06, 0.76):
                q = np.stack([p0 + e * t0, p0 + e * (t0 + 0.18), p0 + e * (t0 + 0.18), p0 + e * t0], axis=1)
                q[:, :, 2] = np.c_[z0, z0, z0 + 0.12, z0 + 0.12]
                q += nrm[facing][:, None] * 0.01
                quads.append(q)
                cols.append(np.broadcast_to(np.array(col) * light, (len(q), 3)))
                deps.append(d[facing] - 0.04)
        if quads:
            self.polys(np.concatenate(deps), np.concatenate(quads), np.concatenate(cols))

    def add_agents(self, snap: Snapshot, attrs: dict[str, np.ndarray]) -> None:
        """Agents of ``snap``; ``attrs`` holds their looks, one row per snapshot row."""
        m = snap.kind != 0
        d = np.hypot(snap.x_m - self.cam_w[0], snap.y_m - self.cam_w[1])
        ahead = (snap.x_m - self.cam_w[0]) * self.fwd_w[0] + (snap.y_m - self.cam_w[1]) * self.fwd_w[1]
        m &= (d < 100) & (ahead > -8)
        f = {k: v[m] for k, v in attrs.items() if k != "rgb"}
        rgb = attrs["rgb"][m]
        kind = snap.kind[m]
        rows = np.arange(int(m.sum()))
        x, y, h, v, s = snap.x_m[m], snap.y_m[m], snap.yaw_rad[m], snap.v_mps[m], snap.s_m[m]
        c = kind == CAR
        if c.any():
            i = rows[c]
            self.car_queue.append((x[c], y[c], h[c], f["length"][i], f["width"][i], f["height"][i], rgb[i, 0],
                                   f["sub"][i]))
        p = kind == PED
        if p.any():
            self._pedestrians(rows[p], x[p], y[p], h[p], v[p], s[p], f, rgb)
        b = kind == BIKE
        if b.any():
            self._bikes(rows[b], x[b], y[b], h[b], s[b], f, rgb)

    def _body_frame(self, x, y, h):
        """Per agent: camera distance (n,), forward, left (n, 3), up (3,) and ground point (n, 3)."""
        n = len(x)
        c, sn = np.cos(h), np.sin(h)
        return (np.hypot(x - self.cam_w[0], y - self.cam_w[1]), np.c_[c, sn, np.zeros(n)],
                np.c_[-sn, c, np.zeros(n)], np.array([0.0, 0.0, 1.0]), np.c_[x, y, np.zeros(n)])

    def _pedestrians(self, i, x, y, h, v, s, f, rgb) -> None:
        """Legs with gait, shoes, torso (long coat for some), swinging arms, hands, head, hair."""
        n = len(i)
        light = self.light
        H = f["height"][i]
        d, fwd, left, up, P = self._body_frame(x, y, h)
        ph = f["phase0"][i] + 2 * np.pi * s / STRIDE_M
        amp = (0.18 * np.clip(v / 1.3, 0.0, 1.25) * 1.6 * np.sin(ph))[:, None]
        hip_z, sh_z = (0.52 * H)[:, None], (0.82 * H)[:, None]
        hip = f["hip"][i][:, None]
        coat = (f["sub"][i] == 1)[:, None]
        top, legs, skin, hair = rgb[i, 0] * light, rgb[i, 1] * light, rgb[i, 2] * light, rgb[i, 3] * light
        near_left = np.einsum("ij,ij->i", left, self.cam_w - P) > 0
        nl = np.where(near_left, -1.0, 1.0)[:, None]  # depth offset sign: far side drawn first
        self.ground_ellipses(d + 0.2, x, y, h, np.full(n, 0.35), np.full(n, 0.25),
                             self.r.ground_rgb["sidewalk"] * 0.5 * light)
        p0s, p1s, rads, cols, deps = [], [], [], [], []

        def cap(a, b, r, col, dd):
            p0s.append(a)
            p1s.append(b)
            rads.append(np.broadcast_to(r, (n,)))
            cols.append(np.broadcast_to(col, (n, 3)))
            deps.append(dd)

        for side in (1.0, -1.0):
            foot = P + fwd * (side * amp) + left * (side * hip)
            hip_top = P + left * (side * hip * 0.8) + up * hip_z
            off = (0.01 * side * nl[:, 0])
            cap(foot + up * 0.05, hip_top, 0.075, legs, d + off)
            cap(foot + fwd * 0.05, foot + fwd * 0.12 + up * 0.05, 0.05, np.array([30, 30, 30]) * light, d + off - 0.001)
        torso_lo = P + up * (hip_z - np.where(coat, 0.25 * H[:, None], 0.0))
        neck = P + up * (sh_z - 0.05)
        cap(torso_lo, neck, np.where(coat[:, 0], 0.22, 0.19), top, d)
        head = P + up * (H[:, None] - 0.12)
        cap(neck, head, 0.05, skin, d - 0.02)
        hands, hand_d = [], []
        for side in (1.0, -1.0):
            sh = P + left * (side * 0.2) + up * (sh_z - 0.05)
            hand = sh + fwd * (-side * 0.5 * amp) + up * -0.55 + left * (side * 0.04)
            off = 0.012 * side * nl[:, 0]
            cap(sh, hand, 0.05, top * 0.9, d + off)
            hands.append(hand)
            hand_d.append(d + off - 0.001)
        self.capsules(np.concatenate(deps), np.concatenate(p0s), np.concatenate(p1s), np.concatenate(rads),
                      np.concatenate(cols))
        self.spheres(np.concatenate(hand_d), np.concatenate(hands), np.full(2 * n, 0.045), np.r_[skin, skin])
        self.spheres(d - 0.021, head, np.full(n, 0.11), skin)
        self.spheres(d - 0.022, head + up * 0.05 - fwd * 0.02, np.full(n, 0.09), hair)

    def _bikes(self, i, x, y, h, s, f, rgb) -> None:
        """Bicycles (tyres, tube frame) and motorbikes (filled wheels, body), each with a rider
        whose legs follow the crank."""
        n = len(i)
        light = self.light
        L = f["length"][i]
        motor = f["sub"][i] == 1
        d, fwd, left, up, P = self._body_frame(x, y, h)
        frame, top, legs, helmet = rgb[i, 0] * light, rgb[i, 1] * light, rgb[i, 2] * light, rgb[i, 3] * light
        wr = np.where(motor, 0.31, 0.34)
        wb = (L / 2 - wr)[:, None]
        rear, front = P - fwd * wb + up * wr[:, None], P + fwd * wb + up * wr[:, None]
        self.ground_ellipses(d + 0.2, x, y, h, L / 2, np.full(n, 0.3), self.r.ground_rgb["road"] * 0.45 * light)
        ang = np.linspace(0, 2 * np.pi, 17)[:-1]
        wheels = np.stack([rear, front], axis=1)  # (n, 2, 3)
        ring = (wheels[:, :, None] + np.cos(ang)[None, None, :, None] * fwd[:, None, None] * wr[:, None, None, None]
                + np.sin(ang)[None, None, :, None] * up * wr[:, None, None, None])
        dd2 = np.repeat(d + 0.01, 2)
        m2 = np.repeat(motor, 2)
        ring = ring.reshape(-1, 16, 3)
        self.polys(dd2[m2], ring[m2], np.broadcast_to(np.array([25, 25, 25]) * light, (int(m2.sum()), 3)))
        thick = np.maximum(1, 2 * self.f * 0.025 / np.maximum(dd2[~m2], 1.0))
        self.rings(dd2[~m2], ring[~m2], thick, np.broadcast_to(np.array([30, 30, 30]) * light, (int((~m2).sum()), 3)))
        seat = P - fwd * 0.2 + up * np.where(motor, 0.8, 0.95)[:, None]
        crank = P + up * 0.3
        bar = front + up * np.where(motor, 0.5, 0.55)[:, None] - fwd * 0.12
        p0s, p1s, rads, cols, deps = [], [], [], [], []

        def cap(a, b, r, col, dd, sel=None):
            sel = np.ones(n, dtype=bool) if sel is None else sel
            p0s.append(a[sel])
            p1s.append(b[sel])
            rads.append(np.broadcast_to(r, (n,))[sel])
            cols.append(np.broadcast_to(col, (n, 3))[sel])
            deps.append(np.broadcast_to(dd, (n,))[sel])

        bic = ~motor
        for a, b in ((rear, crank), (crank, seat), (seat, rear), (crank, bar), (seat, bar - fwd * 0.05), (bar, front)):
            cap(a, b, 0.018, frame, d, bic)
        if motor.any():
            mi = np.flatnonzero(motor)
            body = _box_corners(x[mi], y[mi], np.full(len(mi), 0.35), np.full(len(mi), 0.85), h[mi], L[mi] * 0.6,
                                f["width"][i[mi]] * 0.6)
            self.boxes(d[mi], body, np.repeat((frame[mi] / max(light, 1e-6))[:, None], 6, axis=1))
        ph = f["phase0"][i] + 2 * np.pi * s / CRANK_DEV_M
        hip = seat + up * 0.05
        shoulder = hip + fwd * np.where(motor, 0.2, 0.3)[:, None] + up * 0.55
        near_left = np.einsum("ij,ij->i", left, self.cam_w - P) > 0
        for side, phase in ((1.0, 0.0), (-1.0, np.pi)):
            crank_off = (up * (0.17 * np.sin(ph + phase))[:, None] + fwd * (0.17 * np.cos(ph + phase))[:, None])
            pedal = np.where(motor[:, None], P + left * (side * 0.3) + up * 0.35,
                             crank + crank_off + left * (side * 0.15))
            knee = (hip + pedal) / 2 + fwd * 0.25 + left * (side * 0.12)
            off = np.where(near_left == (side > 0), -0.01, 0.01)
            cap(hip + left * (side * 0.1), knee, 0.07, legs, d + off)
            cap(knee, pedal, 0.06, legs, d + off - 0.001)
            cap(shoulder + left * (side * 0.18), bar + left * (side * 0.25), 0.045, top, d - 0.03)
        cap(hip, shoulder, 0.17, top, d - 0.02)
        self.capsules(np.concatenate(deps), np.concatenate(p0s), np.concatenate(p1s), np.concatenate(rads),
                      np.concatenate(cols))
        head = shoulder + up * 0.22 + fwd * 0.05
        self.spheres(d - 0.04, head, np.full(n, 0.11), np.broadcast_to(np.array([205, 160, 125]) * light, (n, 3)))
        self.spheres(d - 0.041, head + up * 0.04, np.where(motor, 0.125, 0.115), helmet)


def _seg_point_dist(a: np.ndarray, b: np.ndarray, p: np.ndarray) -> float:
    e = b - a
    t = np.clip(np.dot(p - a, e) / max(np.dot(e, e), 1e-12), 0.0, 1.0)
    return float(np.linalg.norm(a + t * e - p))


def _clip_planes(poly: np.ndarray, planes: np.ndarray) -> np.ndarray:
    """Sutherland-Hodgman clip of a camera-frame polygon (k, 3) to the half-spaces
    ``a x + b y + c z + d >= 0`` of ``planes`` (m, 4)."""
    for pl in planes:
        if len(poly) == 0:
            break
        v = poly @ pl[:3] + pl[3]
        out = []
        n = len(poly)
        for i in range(n):
            j = (i + 1) % n
            if v[i] >= 0:
                out.append(poly[i])
            if (v[i] >= 0) != (v[j] >= 0):
                out.append(poly[i] + (v[i] / (v[i] - v[j])) * (poly[j] - poly[i]))
        poly = np.array(out) if out else np.zeros((0, 3))
    return poly
