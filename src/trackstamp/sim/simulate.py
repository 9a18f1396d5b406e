"""``simulate_log``: one simulated drive written as a ROS 2 bag with its ground truth.

The loop: the traffic model steps at 10 Hz; between two steps every laser scan and camera frame
that falls in the interval is made from the interpolated state, and written at once (the log
streams to disk; memory stays flat apart from the ground-truth table).
"""

from __future__ import annotations

import logging
import os
import shutil
import tempfile
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from trackstamp.config import SimConfig
from trackstamp.errors import InputError
from trackstamp.records import Pose2D
from trackstamp.sim import ego as ego_mod
from trackstamp.sim.agents import BIKE, CAR, EGO, LABEL_OF_KIND, PED, Population, Snapshot, Traffic, agent_shapes, interpolate
from trackstamp.sim.laser import LaserSpec, apply_sensor_model, cast_rays
from trackstamp.sim.scene import Scene, make_scene
from trackstamp.sim.writer import BagWriter

log = logging.getLogger(__name__)

T0_NS = 1_700_000_000 * 1_000_000_000
"""Stamp of the log start (a fixed date, never the wall clock: output must be reproducible)."""
STATIC_ID0 = 1_000_000
"""Ids of static primitives in hit arrays start here; agents have ids below."""
SIM_DT_S = 0.1
REAR_AXLE_TO_CENTRE_M = 1.4


@dataclass(frozen=True)
class Scenario:
    population: Population
    seed_offset: int
    n_streets: int = 6
    parked_density: float = 0.6
    tree_density: float = 0.6


SCENARIOS: dict[str, Scenario] = {
    "campus": Scenario(Population(n_cars=14, n_bikes=3, n_peds=30), 0),
    "crowded": Scenario(Population(n_cars=10, n_bikes=9, n_peds=75, p_group=0.35), 2_000_000),
    "design": Scenario(Population(n_cars=14, n_bikes=3, n_peds=30), 1_000_000),
}


@dataclass(frozen=True)
class SimSummary:
    """What a simulation wrote."""

    out: Path
    n_scans: int
    n_images: int
    n_agents: dict[str, int] = field(default_factory=dict)
    duration_s: float = 0.0


@dataclass
class World:
    """Everything needed to make sensor data at one instant (used by the loop and the preview)."""

    scene: Scene
    traffic: Traffic
    spec: LaserSpec
    cfg: SimConfig
    veg_rng: np.random.Generator
    laser_rng: np.random.Generator


def scenario_names() -> list[str]:
    return list(SCENARIOS)


def _rngs(scenario: str, seed: int) -> list[np.random.Generator]:
    sc = SCENARIOS[scenario]
    names = list(SCENARIOS)
    ss = np.random.SeedSequence([int(seed) + sc.seed_offset, names.index(scenario)])
    return [np.random.default_rng(s) for s in ss.spawn(7)]


def make_world(scenario: str, duration_s: float, seed: int, cfg: SimConfig) -> tuple[World, list[np.random.Generator]]:
    if scenario not in SCENARIOS:
        raise InputError(f"unknown scenario {scenario!r}; valid: {', '.join(SCENARIOS)}")
    sc = SCENARIOS[scenario]
    rngs = _rngs(scenario, seed)
    scene = make_scene(rngs[0], n_streets=sc.n_streets, parked_density=sc.parked_density,
                       tree_density=sc.tree_density)
    traffic = Traffic(scene, rngs[1], sc.population, duration_s, SIM_DT_S, cfg.spawn_radius_m)
    spec = LaserSpec.for_mode(cfg.laser_mode, max_range_m=cfg.max_range_m, range_sigma_m=cfg.range_sigma_m,
                              range_quantum_m=cfg.range_quantum_m, dropout_prob=cfg.dropout_prob,
                              mixed_pixel_prob=cfg.mixed_pixel_prob)
    return World(scene, traffic, spec, cfg, rngs[2], rngs[3]), rngs


def ego_base_pose(snap: Snapshot, traffic: Traffic) -> Pose2D:
    """World pose of base_link (rear axle) of the ego in a snapshot."""
    k = int(np.flatnonzero(snap.ids == 0)[0])
    h = float(snap.yaw_rad[k])
    return Pose2D(float(snap.x_m[k] - REAR_AXLE_TO_CENTRE_M * np.cos(h)),
                  float(snap.y_m[k] - REAR_AXLE_TO_CENTRE_M * np.sin(h)), h)


def to_local(pose: Pose2D, xy: np.ndarray) -> np.ndarray:
    """World (N, 2) points into the frame ``pose`` (world_T_frame)."""
    c, s = np.cos(pose.yaw_rad), np.sin(pose.yaw_rad)
    d = xy - np.array([pose.x_m, pose.y_m])
    return np.column_stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]])


@dataclass(frozen=True)
class ScanResult:
    ranges_m: np.ndarray
    hit_id: np.ndarray
    exact_m: np.ndarray
    exact_id: np.ndarray


def make_scan(world: World, snap: Snapshot, base: Pose2D) -> ScanResult:
    """One laser scan at the snapshot's instant, laser mounted at ``ego.LASER_X_M``."""
    sc, spec = world.scene, world.spec
    laser = base.compose(Pose2D(ego_mod.LASER_X_M, 0.0, 0.0))
    lxy = np.array([laser.x_m, laser.y_m])
    si, ci = sc.laser_primitives_near(lxy, spec.max_range_m)
    s0 = to_local(laser, sc.seg_p0_m[si])
    s1 = to_local(laser, sc.seg_p1_m[si])
    sid = si + STATIC_ID0
    cc = sc.circ_c_m[ci]
    cr = sc.circ_r_m[ci]
    cid = ci + STATIC_ID0 + len(sc.seg_p0_m)
    jit = sc.circ_jitter[ci]
    if jit.any():  # leaves move: vegetation returns jitter from scan to scan
        nj = int(jit.sum())
        cc = cc.copy()
        cc[jit] += world.veg_rng.normal(0.0, world.cfg.vegetation_jitter_m, (nj, 2))
        keep = ~jit | (world.veg_rng.random(len(ci)) > 0.25)
        cc, cr, cid = cc[keep], cr[keep], cid[keep]
    cc = to_local(laser, cc)
    d = np.hypot(snap.x_m - lxy[0], snap.y_m - lxy[1])
    near = (snap.kind != EGO) & (d < spec.max_range_m + 13.0)
    ash = agent_shapes(snap, world.traffic.f, near)
    seg0 = np.vstack([s0, to_local(laser, ash.seg_p0_m)])
    seg1 = np.vstack([s1, to_local(laser, ash.seg_p1_m)])
    segid = np.concatenate([sid, ash.seg_owner])
    circ = np.vstack([cc, to_local(laser, ash.circ_c_m)])
    circr = np.concatenate([cr, ash.circ_r_m])
    circid = np.concatenate([cid, ash.circ_owner])
    exact, eid = cast_rays(spec, seg0, seg1, segid, circ, circr, circid)
    meas, mid = apply_sensor_model(exact, eid, spec, world.laser_rng)
    return ScanResult(meas, mid, exact, eid)


def groundtruth_rows(world: World, snap: Snapshot, base: Pose2D) -> dict[str, np.ndarray]:
    """Contract 2 rows (without t_s) for every agent within ``groundtruth_radius_m`` of base_link."""
    f = world.traffic.f
    d = np.hypot(snap.x_m - base.x_m, snap.y_m - base.y_m)
    m = (snap.kind != EGO) & (d <= world.cfg.groundtruth_radius_m)
    ids = snap.ids[m]
    loc = to_local(base, np.column_stack([snap.x_m[m], snap.y_m[m]]))
    yaw = (snap.yaw_rad[m] - base.yaw_rad + np.pi) % (2 * np.pi) - np.pi
    return {"object_id": ids.astype(np.int64), "kind": snap.kind[m], "x_m": loc[:, 0], "y_m": loc[:, 1],
            "yaw_rad": yaw, "length_m": f["length"][ids], "width_m": f["width"][ids],
            "speed_mps": snap.v_mps[m]}


def _stamp_s(ns: int) -> float:
    """Seconds exactly as a reader computes them from a header stamp (sec + 1e-9 nanosec)."""
    return float(ns // 1_000_000_000) + 1e-9 * float(ns % 1_000_000_000)


def simulate_log(out: Path, *, scenario: str = "campus", duration_s: float = 600.0, seed: int = 0,
                 config: SimConfig | None = None, camera: bool = True, preview: Path | None = None,
                 progress: Callable[[float], None] | None = None) -> SimSummary:
    """Simulate ``duration_s`` seconds of ``scenario`` and write a ROS 2 bag (MCAP) at ``out``
    with ``groundtruth.parquet`` inside. Deterministic in its arguments. Refuses an existing,
    non-empty ``out``; writes to a temporary sibling and renames at the end."""
    cfg = config or SimConfig()
    out = Path(out)
    if scenario not in SCENARIOS:
        raise InputError(f"unknown scenario {scenario!r}; valid: {', '.join(SCENARIOS)}")
    if not np.isfinite(duration_s) or duration_s <= 0:
        raise InputError(f"duration must be positive, got {duration_s}")
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise InputError("output exists and is not empty (choose a new path)", path=out)
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", suffix=".partial", dir=out.parent))
    except OSError as e:
        raise InputError(f"cannot write here ({e.strerror})", path=out.parent) from None
    try:
        bag_dir = tmp / out.name
        summary = _run(bag_dir, scenario, float(duration_s), int(seed), cfg, camera, preview, progress)
        if out.exists():
            out.rmdir()
        os.replace(bag_dir, out)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return SimSummary(out, summary.n_scans, summary.n_images, summary.n_agents, summary.duration_s)


def _run(bag_dir: Path, scenario: str, duration_s: float, seed: int, cfg: SimConfig, camera: bool,
         preview: Path | None, progress: Callable[[float], None] | None) -> SimSummary:
    world, rngs = make_world(scenario, duration_s, seed, cfg)
    spec, traffic = world.spec, world.traffic
    odom = ego_mod.Odometry(rngs[4], cfg.odom_scale_sigma, cfg.odom_yaw_bias_sigma_radps,
                            cfg.odom_speed_noise_mps, cfg.odom_yaw_rate_noise_radps)
    b_T_l = ego_mod.base_T_laser(cfg.laser_height_m)
    b_T_c = ego_mod.base_T_camera()
    renderer = None
    if camera:
        from trackstamp.sim.camera import Renderer

        renderer = Renderer(world.scene, traffic, cfg, b_T_c, rngs[5])
    n_scans = int(np.floor(duration_s * spec.rate_hz - 1e-9)) + 1
    scan_ns = T0_NS + np.round(np.arange(n_scans) * 1e9 / spec.rate_hz).astype(np.int64)
    cam_period_ns = int(round(1e9 / cfg.camera_rate_hz))
    n_images = int(np.floor((duration_s * 1e9 - 20_000_000) / cam_period_ns)) + 1 if renderer else 0
    img_ns = T0_NS + 20_000_000 + cam_period_ns * np.arange(max(n_images, 0), dtype=np.int64)
    events = [(int(t), 0, k) for k, t in enumerate(scan_ns)] + [(int(t), 1, j) for j, t in enumerate(img_ns)]
    events.sort()
    preview_t_ns = T0_NS + int(min(duration_s, 0.5 * duration_s) * 1e9)
    preview_done = preview is None

    gt_parts: list[dict[str, np.ndarray]] = []
    gt_t: list[np.ndarray] = []
    seen: dict[int, int] = {}
    prev = traffic.snapshot()
    cur_snap = prev
    last_base: Pose2D | None = None
    last_t = 0.0
    next_progress = 0.0
    ev = 0
    with BagWriter(bag_dir, camera=renderer is not None) as bag:
        bag.write_tf_static(T0_NS, b_T_l, b_T_c if renderer else None)
        while ev < len(events):
            traffic.step()
            cur_snap = traffic.snapshot()
            t_hi = cur_snap.t_s
            while ev < len(events) and (events[ev][0] - T0_NS) * 1e-9 < t_hi - 1e-12:
                t_ns, typ, idx = events[ev]
                ev += 1
                t = (t_ns - T0_NS) * 1e-9
                snap = interpolate(prev, cur_snap, t)
                base = ego_base_pose(snap, traffic)
                if typ == 0:
                    scan = make_scan(world, snap, base)
                    if last_base is None:
                        v_true, w_true, dt = 0.0, 0.0, 0.0
                    else:
                        dt = t - last_t
                        rel = last_base.inverse().compose(base)
                        v_true = rel.x_m / dt if dt > 0 else 0.0
                        w_true = rel.yaw_rad / dt if dt > 0 else 0.0
                    pose, vm, wm = odom.update(dt, max(v_true, 0.0), w_true)
                    last_base, last_t = base, t
                    bag.write_odom(t_ns, pose, vm, wm, tuple(odom.var), (cfg.odom_speed_noise_mps ** 2,
                                                                       cfg.odom_yaw_rate_noise_radps ** 2))
                    bag.write_scan(t_ns, scan.ranges_m, spec.angle_min_rad, spec.angle_increment_rad,
                                   1.0 / spec.rate_hz, spec.min_range_m, spec.max_range_m)
                    rows = groundtruth_rows(world, snap, base)
                    gt_parts.append(rows)
                    gt_t.append(np.full(len(rows["object_id"]), _stamp_s(t_ns)))
                    for oid, kd in zip(rows["object_id"].tolist(), rows["kind"].tolist(), strict=True):
                        seen.setdefault(oid, kd)
                    if not preview_done and t_ns >= preview_t_ns:
                        from trackstamp.sim.preview import write_preview

                        write_preview(preview, world, snap, base, scan, rows, renderer, b_T_l, b_T_c)
                        preview_done = True
                else:
                    jpeg = renderer.render_jpeg(snap, base, t)
                    bag.write_image(t_ns, jpeg)
                    bag.write_camera_info(t_ns, renderer.camera_model)
                if progress is not None and t >= next_progress * duration_s:
                    progress(min(1.0, t / duration_s))
                    next_progress += 0.01
            prev = cur_snap
        counts = dict(bag.counts)
    if not preview_done:
        from trackstamp.sim.preview import write_preview

        write_preview(preview, world, snap, base, scan, rows, renderer, b_T_l, b_T_c)
    df = _groundtruth_frame(gt_parts, gt_t)
    _write_groundtruth(df, bag_dir / "groundtruth.parquet")
    if progress is not None:
        progress(1.0)
    n_agents = {lab: sum(1 for k in seen.values() if k == kd) for kd, lab in LABEL_OF_KIND.items()}
    log.info("simulated %s: %d scans, %d images, agents %s", scenario, counts.get("/scan", 0),
             counts.get("/camera/image/compressed", 0), n_agents)
    return SimSummary(bag_dir, counts.get("/scan", 0), counts.get("/camera/image/compressed", 0), n_agents,
                      duration_s)


def _groundtruth_frame(parts: list[dict[str, np.ndarray]], ts: list[np.ndarray]) -> pd.DataFrame:
    cols = ("object_id", "kind", "x_m", "y_m", "yaw_rad", "length_m", "width_m", "speed_mps")
    cat = {c: (np.concatenate([p[c] for p in parts]) if parts else np.zeros(0)) for c in cols}
    kinds = cat["kind"].astype(np.int64)
    labels = np.array(["", "car", "bike", "pedestrian"], dtype=object)[kinds]
    return pd.DataFrame({
        "t_s": np.concatenate(ts).astype(np.float64) if ts else np.zeros(0),
        "object_id": cat["object_id"].astype(np.int64),
        "label": labels.astype(str) if len(labels) else np.zeros(0, dtype=str),
        "x_m": cat["x_m"].astype(np.float64), "y_m": cat["y_m"].astype(np.float64),
        "yaw_rad": cat["yaw_rad"].astype(np.float64), "length_m": cat["length_m"].astype(np.float64),
        "width_m": cat["width_m"].astype(np.float64), "speed_mps": cat["speed_mps"].astype(np.float64),
    })


def _write_groundtruth(df: pd.DataFrame, path: Path) -> None:
    try:
        from trackstamp.io.groundtruth import write_groundtruth
    except ImportError:  # the io package is written in parallel; Contract 2 by hand
        df.to_parquet(path, index=False)
        return
    write_groundtruth(df, path)


__all__ = ["SCENARIOS", "SimSummary", "simulate_log", "scenario_names", "BIKE", "CAR", "PED"]
