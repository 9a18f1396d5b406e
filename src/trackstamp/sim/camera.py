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
        # ground polygons grouped by kind
        self.ground = {}
        for kind in ("lawn", "sidewalk", "road", "zebra", "mark"):
            polys = [p for k, p in sc.ground if k == kind]
            arr = np.array([np.c_[p, np.zeros(len(p))] for p in polys]) if polys else np.zeros((0, 4, 3))
            self.ground[kind] = arr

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
    def render(self, snap: Snapshot, base: Pose2D, t_s: float) -> np.ndarray:
        """(H, W, 3) uint8 RGB image at ``t_s`` of the world in ``snap`` seen from ``base``."""
        M = self._cam_T_world(base)
        ctx = _Ctx(self, M, t_s)
        img = ctx.img
        # sky gradient and a far-ground band below the horizon
        hv = ctx.horizon_v()
        rows = np.arange(self.H, dtype=np.float64)
        a = np.clip((hv - rows) / max(hv, 1.0), 0.0, 1.0)[:, None]
        sky = (self.sky_horizon[None] * (1 - a) + self.sky_zenith[None] * a) * ctx.light
        img[:] = np.clip(sky, 0, 255).astype(np.uint8)[:, None, :]
        h0 = int(np.clip(np.floor(hv), 0, self.H))
        img[h0:] = np.clip(self.ground_rgb["lawn"] * 0.8 * ctx.light, 0, 255).astype(np.uint8)
        for kind in ("lawn", "sidewalk", "road", "zebra", "mark"):
            ctx.fill_ground(self.ground[kind], self.ground_rgb[kind])
        ctx.add_buildings()
        ctx.add_static_objects()
        ctx.add_agents(snap)
        ctx.flush()
        img = ctx.img
        if self._maps is not None:
            img = cv2.remap(img, self._maps[0], self._maps[1], cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        return self._sensor(img, t_s)

    def _sensor(self, img: np.ndarray, t_s: float) -> np.ndarray:
        cfg = self.cfg
        oy, ox = int(self.rng.integers(0, 64)), int(self.rng.integers(0, 64))
        noise = self.noise_tile[oy:oy + self.H, ox:ox + self.W]
        sigma = cfg.image_noise_sigma
        out = img.astype(np.float32)
        if cfg.degrade_from_s is not None and t_s >= cfg.degrade_from_s:
            if cfg.degrade_kind == "dark":
                out *= max(0.0, 1.0 - cfg.degrade_strength)
                sigma = sigma * 2.0
            else:
                sigma = float(np.hypot(sigma, cfg.degrade_strength * 255.0))
        out += noise * sigma
        return np.clip(out, 0, 255).astype(np.uint8)

    def render_jpeg(self, snap: Snapshot, base: Pose2D, t_s: float) -> bytes:
        img = self.render(snap, base, t_s)
        ok, buf = cv2.imencode(".jpg", cv2.cvtColor(img, cv2.COLOR_RGB2BGR),
                               [int(cv2.IMWRITE_JPEG_QUALITY), int(self.cfg.jpeg_quality)])
        if not ok:  # pragma: no cover - OpenCV always encodes a uint8 image
            raise RuntimeError("JPEG encoding failed")
        return buf.tobytes()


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
        self.seq = 0
        self.light = r.level * (1.0 + 0.06 * np.sin(2 * np.pi * t_s / 75.0 + r.light_phase))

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
        """Project (n, k, 3) polygons, clipping at the near plane; returns int32 pixel polygons
        and the indices of the input polygons they came from (culled ones dropped)."""
        if len(q_world) == 0:
            return [], np.zeros(0, dtype=np.int64)
        pc = self.to_cam(q_world)
        z = pc[..., 2]
        zmin, zmax = z.min(axis=1), z.max(axis=1)
        keep = zmax > NEAR_M
        out, idx = [], []
        inside = np.flatnonzero(keep & (zmin >= NEAR_M))
        if len(inside):
            uv = self.proj(pc[inside])
            u, v = uv[..., 0], uv[..., 1]
            vis = ~((u.max(1) < 0) | (u.min(1) >= self.W) | (v.max(1) < 0) | (v.min(1) >= self.H))
            uv = np.clip(uv[vis], -1e5, 1e5)
            pix = np.round(uv * 4).astype(np.int32)  # 2 bits of sub-pixel precision
            out.extend(list(pix))
            idx.extend(inside[vis].tolist())
        for i in np.flatnonzero(keep & (zmin < NEAR_M)):
            poly = _clip_near(pc[i])
            if len(poly) < 3:
                continue
            uv = np.clip(self.proj(poly), -1e5, 1e5)
            if uv[:, 0].max() < 0 or uv[:, 0].min() >= self.W or uv[:, 1].max() < 0 or uv[:, 1].min() >= self.H:
                continue
            out.append(np.round(uv * 4).astype(np.int32))
            idx.append(int(i))
        return out, np.array(idx, dtype=np.int64)

    def fill_ground(self, quads: np.ndarray, rgb: np.ndarray) -> None:
        if len(quads) == 0:
            return
        d = np.linalg.norm(quads.mean(axis=1)[:, :2] - self.cam_w[:2], axis=1)
        ahead = (quads.mean(axis=1)[:, :2] - self.cam_w[:2]) @ self.fwd_w[:2] > -25.0
        sel = quads[(d < FAR_M) & ahead]
        polys, _ = self._polys_2d(sel)
        if polys:
            col = tuple(float(c) for c in np.clip(rgb * self.light, 0, 255))
            cv2.fillPoly(self.img, polys, col, lineType=cv2.LINE_8, shift=2)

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
            else:
                cv2.ellipse(img, geo[0], geo[1], 0.0, 0.0, 360.0, col, -1, lineType=cv2.LINE_8, shift=2)
        self.items = []

    # ---- scene parts
    def add_buildings(self) -> None:
        r = self.r
        to_cam = r.f_centre - self.cam_w
        dist = np.linalg.norm(to_cam[:, :2], axis=1)
        facing = np.einsum("ij,ij->i", r.f_normal, -to_cam) > 0
        # a face is in front if any corner is
        ahead = ((r.f_quads[:, :, :2] - self.cam_w[:2]) @ self.fwd_w[:2]).max(axis=1) > 0
        sel = np.flatnonzero(facing & ahead & (dist < FAR_M + 40))
        if len(sel) == 0:
            return
        polys, idx = self._polys_2d(r.f_quads[sel])
        cols = self.shade(r.f_rgb[sel[idx]], r.f_normal[sel[idx]])
        for poly, k, col in zip(polys, sel[idx], cols, strict=True):
            q = r.f_quads[k]
            # painter's depth: the face's nearest point along the ground
            d = _seg_point_dist(q[0, :2], q[1, :2], self.cam_w[:2])
            self.add_poly(d + 0.5, poly, col)
            win = r.f_windows[k]
            if len(win) and d < 90:
                wp, _ = self._polys_2d(win)
                glass = np.array([60, 75, 95]) if r.f_style[k] != 1 else np.array([70, 95, 120])
                gl = np.clip(glass * (0.8 + 0.4 * (k % 3) / 2) * self.light, 0, 255)
                self.add_multi(d + 0.49, wp, gl)

    def add_static_objects(self) -> None:
        sc = self.r.scene
        f = self.f
        # walls
        if len(sc.walls):
            w = sc.walls
            mid = (w[:, :2] + w[:, 2:4]) / 2
            near = self._near(mid, 80)
            for i in near:
                q = np.array([[w[i, 0], w[i, 1], 0], [w[i, 2], w[i, 3], 0], [w[i, 2], w[i, 3], w[i, 4]],
                              [w[i, 0], w[i, 1], w[i, 4]]])
                polys, _ = self._polys_2d(q[None])
                if polys:
                    e = q[1] - q[0]
                    nrm = np.array([e[1], -e[0], 0.0]) / (np.linalg.norm(e) + 1e-9)
                    if np.dot(nrm, self.cam_w - q[0]) < 0:
                        nrm = -nrm
                    col = self.shade(np.array([150, 140, 130]) * (0.8 + 0.3 * (i % 4) / 3), nrm)
                    self.add_poly(_seg_point_dist(q[0, :2], q[1, :2], self.cam_w[:2]), polys[0], col)
        # trees: trunk and crown
        if len(sc.trees):
            t = sc.trees
            for i in self._near(t[:, :2], 90):
                x, y, tr, th, cr = t[i]
                d = self._dist(x, y)
                self._cylinder(d, np.array([x, y, 0.0]), np.array([x, y, th]), tr, np.array([95, 75, 55]))
                for k, (ox, oy, oz, s) in enumerate(((0, 0, 0.9, 1.0), (0.35, 0.2, 0.6, 0.75), (-0.3, -0.25, 0.5, 0.7))):
                    c = np.array([x + ox * cr, y + oy * cr, th + oz * cr])
                    col = sc.tree_rgb[i] * (0.85 + 0.15 * k) * (0.7 if self.r.overcast else 1.0)
                    self._sphere(d - 0.01 * k, c, cr * s, np.clip(col * self.light, 0, 255))
        if len(sc.poles):
            p = sc.poles
            for i in self._near(p[:, :2], 70):
                x, y, pr, ph = p[i]
                d = self._dist(x, y)
                self._cylinder(d, np.array([x, y, 0.0]), np.array([x, y, ph]), pr, np.array([110, 112, 115]))
                if ph > 4.5:
                    self._sphere(d - 0.01, np.array([x, y, ph]), 0.18, np.clip(np.array([230, 228, 210]) * self.light, 0, 255))
        if len(sc.bushes):
            b = sc.bushes
            for i in self._near(b[:, :2], 70):
                x, y, br, bh = b[i]
                d = self._dist(x, y)
                c = self.to_cam(np.array([[x, y, bh / 2]]))[0]
                if c[2] < NEAR_M:
                    continue
                uv = self.proj(c)
                ax = (int(max(1, 4 * f * br / c[2])), int(max(1, 4 * f * bh / 2 / c[2])))
                self.add_ellipse(d, (int(uv[0] * 4), int(uv[1] * 4)), ax, np.clip(sc.bush_rgb[i] * self.light, 0, 255))
        if len(sc.parked):
            pk = sc.parked
            near = self._near(pk[:, :2], 90)
            if len(near):
                self._cars(pk[near, 0], pk[near, 1], pk[near, 2], pk[near, 3], pk[near, 4], pk[near, 5],
                           sc.parked_rgb[near], np.zeros(len(near), dtype=np.int64))

    def _near(self, xy: np.ndarray, radius: float) -> np.ndarray:
        d = xy - self.cam_w[:2]
        ahead = d @ self.fwd_w[:2]
        dist = np.hypot(d[:, 0], d[:, 1])
        return np.flatnonzero((dist < radius) & (ahead > -3.0))

    def _dist(self, x: float, y: float) -> float:
        return float(np.hypot(x - self.cam_w[0], y - self.cam_w[1]))

    def _cylinder(self, depth: float, p0: np.ndarray, p1: np.ndarray, radius: float, rgb: np.ndarray,
                  shade: bool = True) -> None:
        """A vertical-ish cylinder as a thick line between its end points (round caps)."""
        c = self.to_cam(np.vstack([p0, p1]))
        if c[:, 2].max() < NEAR_M:
            return
        if c[:, 2].min() < NEAR_M:
            a, b = c
            tt = (NEAR_M - a[2]) / (b[2] - a[2])
            if a[2] < NEAR_M:
                a = a + tt * (b - a)
            else:
                b = a + tt * (b - a)
            c = np.vstack([a, b])
        uv = self.proj(c)
        zc = float(c[:, 2].mean())
        thick = int(max(1, 2 * self.f * radius / zc))
        col = np.clip(rgb * (0.9 if shade else 1.0) * self.light, 0, 255) if shade else rgb
        self.add_line(depth, (int(uv[0, 0] * 4), int(uv[0, 1] * 4)), (int(uv[1, 0] * 4), int(uv[1, 1] * 4)),
                      thick, col)

    def _sphere(self, depth: float, c: np.ndarray, radius: float, rgb: np.ndarray) -> None:
        pc = self.to_cam(c[None])[0]
        if pc[2] < NEAR_M + radius:
            return
        uv = self.proj(pc)
        if not (-200 < uv[0] < self.W + 200 and -200 < uv[1] < self.H + 200):
            return
        self.add_circle(depth, (int(uv[0] * 4), int(uv[1] * 4)), int(4 * self.f * radius / pc[2]), rgb)

    def _cars(self, x, y, yaw, length, width, height, rgb, sub) -> None:
        """Cars, vans and trucks: body box, glass cabin (or cab + cargo box), wheels, lights."""
        n = len(x)
        dist = np.hypot(x - self.cam_w[0], y - self.cam_w[1])
        truck = sub == 2
        van = sub == 1
        body_top = np.where(truck, 1.1, 0.25 + 0.48 * height)
        body_top = np.where(van, 0.25 + 0.45 * height, body_top)
        body = _box_corners(x, y, np.full(n, 0.25), body_top, yaw, length, width)
        cab_len = np.where(truck, np.minimum(2.2, 0.25 * length), np.where(van, 0.8 * length, 0.5 * length))
        cab_shift = np.where(truck, length / 2 - cab_len / 2, np.where(van, 0.05 * length, -0.06 * length))
        cab_w = np.where(truck, width, 0.88 * width)
        cab_top = np.where(truck, 2.8, height)
        cx = x + np.cos(yaw) * cab_shift
        cy = y + np.sin(yaw) * cab_shift
        cab = _box_corners(cx, cy, body_top, cab_top, yaw, cab_len, cab_w)
        cargo_len = np.maximum(0.5, length - cab_len - 0.2)
        kx = x - np.cos(yaw) * (length / 2 - cargo_len / 2)
        ky = y - np.sin(yaw) * (length / 2 - cargo_len / 2)
        cargo = _box_corners(kx, ky, np.full(n, 1.0), height, yaw, cargo_len, width)
        shadow = _box_corners(x, y, np.full(n, 0.02), np.full(n, 0.02), yaw, length * 1.05, width * 1.1)[:, :4]
        glass = np.array([55, 70, 85])
        for i in range(n):
            d = float(dist[i])
            sp, _ = self._polys_2d(shadow[i][None])
            if sp:
                self.add_poly(d + 0.3, sp[0], np.clip(self.r.ground_rgb["road"] * 0.45 * self.light, 0, 255))
            self._box(d, body[i], rgb[i])
            if truck[i]:
                self._box(d - 0.01, cargo[i], np.array([200, 200, 195]) * (0.8 + 0.2 * (i % 3)))
                self._box(d - 0.02, cab[i], rgb[i], glass_sides=(5,), glass=glass)
            else:
                self._box(d - 0.01, cab[i], rgb[i], glass_sides=(2, 3, 4, 5), glass=glass)
            self._wheels(d - 0.03, x[i], y[i], yaw[i], length[i], width[i])
            self._lights(d - 0.04, body[i], body_top[i])

    def _box(self, depth: float, corners: np.ndarray, rgb: np.ndarray, glass_sides=(), glass=None) -> None:
        quads = corners[BOX_FACES]
        centre = corners.mean(axis=0)
        fc = quads.mean(axis=1)
        nrm = np.cross(quads[:, 1] - quads[:, 0], quads[:, 2] - quads[:, 1])
        nrm /= np.linalg.norm(nrm, axis=1, keepdims=True) + 1e-12
        out = np.einsum("ij,ij->i", nrm, fc - centre) < 0
        nrm[out] = -nrm[out]
        vis = np.einsum("ij,ij->i", nrm, self.cam_w - fc) > 0
        sel = np.flatnonzero(vis)
        polys, idx = self._polys_2d(quads[sel])
        for poly, k in zip(polys, sel[idx], strict=True):
            base = glass if (k in glass_sides and glass is not None) else rgb
            col = self.shade(np.asarray(base, dtype=np.float64), nrm[k])
            if k == 0 and glass is not None:
                col = np.clip(col * 1.05, 0, 255)
            self.add_poly(depth, poly, col)

    def _wheels(self, depth, x, y, yaw, length, width) -> None:
        r = 0.33
        ang = np.linspace(0, 2 * np.pi, 11)[:-1]
        c, s = np.cos(yaw), np.sin(yaw)
        fwd = np.array([c, s, 0.0])
        left = np.array([-s, c, 0.0])
        side = 1.0 if np.dot(left, self.cam_w - np.array([x, y, 0])) > 0 else -1.0
        for ax in (length / 2 - 0.85, -(length / 2 - 0.8)):
            centre = np.array([x, y, r]) + fwd * ax + left * side * (width / 2 + 0.01)
            ring = centre + np.outer(np.cos(ang), fwd) * r + np.outer(np.sin(ang), [0, 0, 1.0]) * r
            polys, _ = self._polys_2d(ring[None])
            if polys:
                self.add_poly(depth, polys[0], np.array([25, 25, 28]) * self.light)
            hub = centre + left * side * 0.005
            ring2 = hub + np.outer(np.cos(ang), fwd) * r * 0.5 + np.outer(np.sin(ang), [0, 0, 1.0]) * r * 0.5
            polys, _ = self._polys_2d(ring2[None])
            if polys:
                self.add_poly(depth - 0.001, polys[0], np.array([150, 150, 155]) * self.light)

    def _lights(self, depth, body, top) -> None:
        # front face corners 3, 0 (bottom) ; rear 1, 2
        for (a, b), col in (((3, 0), (235, 235, 220)), ((1, 2), (200, 30, 30))):
            p0, p1 = body[a], body[b]
            e = p1 - p0
            z0 = top - 0.22
            for t0 in (0.06, 0.76):
                q = np.array([p0 + e * t0, p0 + e * (t0 + 0.18), p0 + e * (t0 + 0.18), p0 + e * t0])
                q[:, 2] = [z0, z0, z0 + 0.12, z0 + 0.12]
                mid = q.mean(axis=0)
                nrm = np.cross(e, [0, 0, 1.0])
                centre = body.mean(axis=0)
                if np.dot(nrm, mid - centre) < 0:
                    nrm = -nrm
                if np.dot(nrm, self.cam_w - mid) <= 0:
                    continue
                polys, _ = self._polys_2d((q + nrm / (np.linalg.norm(nrm) + 1e-9) * 0.01)[None])
                if polys:
                    self.add_poly(depth, polys[0], np.clip(np.array(col) * self.light, 0, 255))

    def add_agents(self, snap: Snapshot) -> None:
        f = self.r.traffic.f
        rgb = self.r.traffic.rgb
        m = snap.kind != 0
        d = np.hypot(snap.x_m - self.cam_w[0], snap.y_m - self.cam_w[1])
        ahead = (snap.x_m - self.cam_w[0]) * self.fwd_w[0] + (snap.y_m - self.cam_w[1]) * self.fwd_w[1]
        m &= (d < 100) & (ahead > -8)
        ids = snap.ids[m]
        kind = snap.kind[m]
        x, y, h, v, s = snap.x_m[m], snap.y_m[m], snap.yaw_rad[m], snap.v_mps[m], snap.s_m[m]
        c = kind == CAR
        if c.any():
            i = ids[c]
            self._cars(x[c], y[c], h[c], f["length"][i], f["width"][i], f["height"][i], rgb[i, 0], f["sub"][i])
        for k in np.flatnonzero(kind == PED):
            self._pedestrian(ids[k], x[k], y[k], h[k], v[k], s[k], f, rgb)
        for k in np.flatnonzero(kind == BIKE):
            self._bike(ids[k], x[k], y[k], h[k], s[k], f, rgb)

    def _pedestrian(self, i, x, y, h, v, s, f, rgb) -> None:
        H = f["height"][i]
        d = self._dist(x, y)
        c, sn = np.cos(h), np.sin(h)
        fwd = np.array([c, sn, 0.0])
        left = np.array([-sn, c, 0.0])
        P = np.array([x, y, 0.0])
        ph = f["phase0"][i] + 2 * np.pi * s / STRIDE_M
        amp = 0.18 * np.clip(v / 1.3, 0.0, 1.25) * 1.6
        hip_z, sh_z = 0.52 * H, 0.82 * H
        hip = f["hip"][i]
        top, legs, skin, hair = rgb[i, 0], rgb[i, 1], rgb[i, 2], rgb[i, 3]
        light = self.light
        # shadow
        sp = self._ellipse_ground(P, 0.35, 0.25, h)
        if sp is not None:
            self.add_poly(d + 0.2, sp, np.clip(self.r.ground_rgb["sidewalk"] * 0.5 * light, 0, 255))
        coat = f["sub"][i] == 1
        for side, sgn in ((1, 1.0), (-1, -1.0)):
            foot = P + fwd * (sgn * amp * np.sin(ph)) + left * side * hip
            knee_top = P + left * side * hip * 0.8 + np.array([0, 0, hip_z])
            self._cylinder(d + 0.01 * side, foot + np.array([0, 0, 0.05]), knee_top, 0.075, legs)
            self._cylinder(d + 0.01 * side - 0.001, foot + fwd * 0.05, foot + fwd * 0.12 + np.array([0, 0, 0.05]), 0.05,
                           np.array([30, 30, 30]))
        torso_lo = P + np.array([0, 0, hip_z - (0.25 * H if coat else 0.0)])
        self._cylinder(d, torso_lo, P + np.array([0, 0, sh_z - 0.05]), 0.19 if not coat else 0.22, top)
        for side, sgn in ((1, -1.0), (-1, 1.0)):
            sh = P + left * side * 0.2 + np.array([0, 0, sh_z - 0.05])
            hand = sh + fwd * (sgn * 0.5 * amp * np.sin(ph)) + np.array([0, 0, -0.55]) + left * side * 0.04
            self._cylinder(d - 0.01, sh, hand, 0.05, top * 0.9)
            self._sphere(d - 0.011, hand, 0.045, np.clip(skin * light, 0, 255))
        head = P + np.array([0, 0, H - 0.12])
        self._cylinder(d - 0.02, P + np.array([0, 0, sh_z - 0.05]), head, 0.05, skin)
        self._sphere(d - 0.021, head, 0.11, np.clip(skin * light, 0, 255))
        self._sphere(d - 0.022, head + np.array([0, 0, 0.05]) - fwd * 0.02, 0.09, np.clip(hair * light, 0, 255))

    def _bike(self, i, x, y, h, s, f, rgb) -> None:
        d = self._dist(x, y)
        L = f["length"][i]
        motor = f["sub"][i] == 1
        c, sn = np.cos(h), np.sin(h)
        fwd = np.array([c, sn, 0.0])
        left = np.array([-sn, c, 0.0])
        P = np.array([x, y, 0.0])
        frame, top, legs, helmet = rgb[i, 0], rgb[i, 1], rgb[i, 2], rgb[i, 3]
        light = self.light
        wr = 0.34 if not motor else 0.31
        wb = L / 2 - wr
        rear, front = P - fwd * wb + np.array([0, 0, wr]), P + fwd * wb + np.array([0, 0, wr])
        sp = self._ellipse_ground(P, L / 2, 0.3, h)
        if sp is not None:
            self.add_poly(d + 0.2, sp, np.clip(self.r.ground_rgb["road"] * 0.45 * light, 0, 255))
        ang = np.linspace(0, 2 * np.pi, 17)[:-1]
        for centre in (rear, front):
            ring = centre + np.outer(np.cos(ang), fwd) * wr + np.outer(np.sin(ang), [0, 0, 1.0]) * wr
            polys, _ = self._polys_2d(ring[None])
            if polys:
                if motor:
                    self.add_poly(d + 0.01, polys[0], np.array([25, 25, 25]) * light)
                else:
                    thick = max(4, int(4 * 2 * self.f * 0.02 / max(d, 1)))
                    self.items.append((-(d + 0.01), self.seq, 5, (polys[0], thick), (30.0, 30.0, 30.0)))
                    self.seq += 1
        seat = P - fwd * 0.2 + np.array([0, 0, 0.95 if not motor else 0.8])
        crank = P + np.array([0, 0, 0.3])
        bar = front + np.array([0, 0, 0.55 if not motor else 0.5]) - fwd * 0.12
        if motor:
            body = _box_corners(np.array([x]), np.array([y]), np.array([0.35]), np.array([0.85]), np.array([h]),
                                np.array([L * 0.6]), np.array([f["width"][i] * 0.6]))[0]
            self._box(d, body, frame)
        else:
            for a, b in ((rear, crank), (crank, seat), (seat, rear), (crank, bar), (seat, bar - fwd * 0.05),
                         (bar, front)):
                self._cylinder(d, a, b, 0.018, frame)
        # rider
        ph = f["phase0"][i] + 2 * np.pi * s / CRANK_DEV_M
        hip = seat + np.array([0, 0, 0.05])
        shoulder = hip + fwd * (0.3 if not motor else 0.2) + np.array([0, 0, 0.55])
        for side in (1, -1):
            pedal = crank + (np.array([0, 0, 0.17 * np.sin(ph + (0 if side > 0 else np.pi))])
                             + fwd * 0.17 * np.cos(ph + (0 if side > 0 else np.pi))) * (0.0 if motor else 1.0)
            pedal = pedal + left * side * 0.15
            if motor:
                pedal = P + left * side * 0.3 + np.array([0, 0, 0.35])
            knee = (hip + pedal) / 2 + fwd * 0.25 + left * side * 0.12
            self._cylinder(d - 0.01 * side, hip + left * side * 0.1, knee, 0.07, legs)
            self._cylinder(d - 0.01 * side, knee, pedal, 0.06, legs)
            self._cylinder(d - 0.03, shoulder + left * side * 0.18, bar + left * side * 0.25, 0.045, top)
        self._cylinder(d - 0.02, hip, shoulder, 0.17, top)
        head = shoulder + np.array([0, 0, 0.22]) + fwd * 0.05
        self._sphere(d - 0.04, head, 0.11, np.clip(rgb[i, 2] * 0.0 + np.array([205, 160, 125]) * light, 0, 255))
        self._sphere(d - 0.041, head + np.array([0, 0, 0.04]), 0.125 if motor else 0.115,
                     np.clip(helmet * light, 0, 255))

    def _ellipse_ground(self, P, a, b, yaw):
        ang = np.linspace(0, 2 * np.pi, 9)[:-1]
        c, s = np.cos(yaw), np.sin(yaw)
        pts = np.column_stack([P[0] + a * np.cos(ang) * c - b * np.sin(ang) * s,
                               P[1] + a * np.cos(ang) * s + b * np.sin(ang) * c, np.full(8, 0.02)])
        polys, _ = self._polys_2d(pts[None])
        return polys[0] if polys else None


def _seg_point_dist(a: np.ndarray, b: np.ndarray, p: np.ndarray) -> float:
    e = b - a
    t = np.clip(np.dot(p - a, e) / max(np.dot(e, e), 1e-12), 0.0, 1.0)
    return float(np.linalg.norm(a + t * e - p))


def _clip_near(poly: np.ndarray) -> np.ndarray:
    """Sutherland-Hodgman clip of a camera-frame polygon (k, 3) to z >= NEAR_M."""
    out = []
    n = len(poly)
    for i in range(n):
        a, b = poly[i], poly[(i + 1) % n]
        ina, inb = a[2] >= NEAR_M, b[2] >= NEAR_M
        if ina:
            out.append(a)
        if ina != inb:
            t = (NEAR_M - a[2]) / (b[2] - a[2])
            out.append(a + t * (b - a))
    return np.array(out) if out else np.zeros((0, 3))
