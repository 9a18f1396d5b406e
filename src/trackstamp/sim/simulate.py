"""``simulate_log``: one simulated drive written as a ROS 2 bag with its ground truth.

The loop: the traffic model steps at 5 Hz (``SIM_DT_S``); every laser scan and camera frame
between two steps is made from the interpolated state. Scans are cast in batches of a 0.6 s
window, camera frames are rendered by worker processes meanwhile, and everything is written
in time order as soon as it is ready (the log streams to disk; memory grows only with the
ground-truth table, about 25 MB per simulated minute).
"""

from __future__ import annotations

import logging
import multiprocessing
import os
import shutil
import sys
import tempfile
from collections import deque
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from trackstamp.config import SimConfig
from trackstamp.errors import InputError
from trackstamp.io.atomic import ensure_dir
from trackstamp.records import Pose2D
from trackstamp.sim import ego as ego_mod
from trackstamp.sim.agents import (
    BIKE,
    CAR,
    EGO,
    LABEL_OF_KIND,
    PED,
    Population,
    Snapshot,
    Traffic,
    agent_shapes,
    interpolate,
)
from trackstamp.sim.laser import LaserSpec, apply_sensor_model, cast_rays_batch
from trackstamp.sim.scene import K_WALL, Scene, make_scene
from trackstamp.sim.writer import BagWriter

log = logging.getLogger(__name__)

T0_NS = 1_700_000_000 * 1_000_000_000
"""Stamp of the log start (a fixed date, never the wall clock: output must be reproducible)."""
STATIC_ID0 = 1_000_000
"""Ids of static primitives in hit arrays start here; agents have ids below."""
SIM_DT_S = 0.2
REAR_AXLE_TO_CENTRE_M = ego_mod.REAR_AXLE_TO_CENTRE_M


@dataclass(frozen=True)
class Scenario:
    population: Population
    seed_offset: int
    n_streets: int = 6
    parked_density: float = 0.6
    tree_density: float = 0.6


SCENARIOS: dict[str, Scenario] = {
    # target numbers inside the spawn ring; campus gives ~6-10 % bike samples (the paper: 6 %)
    "campus": Scenario(Population(n_cars=18, n_bikes=4, n_peds=26), 0),
    "crowded": Scenario(Population(n_cars=10, n_bikes=12, n_peds=75, p_group=0.35), 2_000_000),
    # campus's population. p_bike_ahead (agents.py Traffic._spawn_bike_ahead: bikes put on the ego's lane
    # ahead of it, followed end-on) is off: measured at 0.25 (session 12, tools/make_default_profile.py
    # docstring) it gives the design set end-on bikes (moving bike scans within 30 m seen end-on 16 -> 60 %;
    # campus 3201/3202/3401/3402 36 %, demo seed 2026 74 %) and fixes demo track 723, but its profile labels
    # the tuning pairs worse (pedestrians with tracker speed spikes become bikes); design logs stay as before
    "design": Scenario(Population(n_cars=18, n_bikes=4, n_peds=26, p_bike_ahead=0.0), 1_000_000),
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
    """World pose of base_link (rear axle) of the ego in a snapshot (also an interpolated one):
    from the ego's arc length along its route, so that it moves as a car does (along its
    heading) between the traffic model's steps too."""
    k = int(np.flatnonzero(snap.ids == 0)[0])
    return Pose2D(*traffic.ego_base_pose(float(snap.s_m[k])))


def to_local(pose: Pose2D, xy: np.ndarray) -> np.ndarray:
    """World (N, 2) points into the frame ``pose`` (world_T_frame)."""
    c, s = np.cos(pose.yaw_rad), np.sin(pose.yaw_rad)
    d = xy - np.array([pose.x_m, pose.y_m])
    return np.column_stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]])


@dataclass(frozen=True)
class ScanResult:
    """Scans of one batch: measured ``ranges_m`` (B, n) and ids of what each beam hit
    (agent id, STATIC_ID0 + primitive, laser.MIXED or laser.NO_HIT); the exact ranges too."""

    ranges_m: np.ndarray
    hit_id: np.ndarray
    exact_m: np.ndarray
    exact_id: np.ndarray


def _to_local_rows(xy: np.ndarray, px: np.ndarray, py: np.ndarray, pyaw: np.ndarray) -> np.ndarray:
    c, s = np.cos(pyaw), np.sin(pyaw)
    dx, dy = xy[:, 0] - px, xy[:, 1] - py
    return np.column_stack([c * dx + s * dy, -s * dx + c * dy])


def make_scans(world: World, snaps: list[Snapshot], bases: list[Pose2D]) -> ScanResult:
    """Laser scans at the snapshots' instants (one per snapshot), cast in one batch."""
    sc, spec = world.scene, world.spec
    nb = len(snaps)
    lasers = [b.compose(Pose2D(ego_mod.LASER_X_M, 0.0, 0.0)) for b in bases]
    lx = np.array([p.x_m for p in lasers])
    ly = np.array([p.y_m for p in lasers])
    lyaw = np.array([p.yaw_rad for p in lasers])
    si_l, ci_l = zip(*[sc.laser_primitives_near(np.array([lx[b], ly[b]]), spec.max_range_m) for b in range(nb)],
                     strict=True)
    s_scan = np.repeat(np.arange(nb), [len(x) for x in si_l])
    c_scan = np.repeat(np.arange(nb), [len(x) for x in ci_l])
    si = np.concatenate(si_l)
    ci = np.concatenate(ci_l)
    cc = sc.circ_c_m[ci]
    cr = sc.circ_r_m[ci]
    cid = ci + STATIC_ID0 + len(sc.seg_p0_m)
    jit = sc.circ_jitter[ci]
    if jit.any():  # leaves move: vegetation returns jitter from scan to scan
        cc = cc.copy()
        cc[jit] += world.veg_rng.normal(0.0, world.cfg.vegetation_jitter_m, (int(jit.sum()), 2))
        keep = ~jit | (world.veg_rng.random(len(ci)) > 0.25)
        cc, cr, cid, c_scan = cc[keep], cr[keep], cid[keep], c_scan[keep]
    # agents of every scan in one merged snapshot
    n_rows = [len(sn.ids) for sn in snaps]
    row_scan = np.repeat(np.arange(nb), n_rows)
    merged = Snapshot(0.0, np.concatenate([sn.ids for sn in snaps]), np.concatenate([sn.kind for sn in snaps]),
                      np.concatenate([sn.x_m for sn in snaps]), np.concatenate([sn.y_m for sn in snaps]),
                      np.concatenate([sn.yaw_rad for sn in snaps]), np.concatenate([sn.v_mps for sn in snaps]),
                      np.concatenate([sn.s_m for sn in snaps]))
    d = np.hypot(merged.x_m - lx[row_scan], merged.y_m - ly[row_scan])
    near = (merged.kind != EGO) & (d < spec.max_range_m + 13.0)
    ash = agent_shapes(merged, world.traffic.f, near)
    a_s_scan = row_scan[ash.seg_row]
    a_c_scan = row_scan[ash.circ_row]
    seg_scan = np.concatenate([s_scan, a_s_scan])
    seg0w = np.vstack([sc.seg_p0_m[si], ash.seg_p0_m])
    seg1w = np.vstack([sc.seg_p1_m[si], ash.seg_p1_m])
    circ_scan = np.concatenate([c_scan, a_c_scan])
    circw = np.vstack([cc, ash.circ_c_m])
    px, py, pyaw = lx[seg_scan], ly[seg_scan], lyaw[seg_scan]
    seg0 = _to_local_rows(seg0w, px, py, pyaw)
    seg1 = _to_local_rows(seg1w, px, py, pyaw)
    circ = _to_local_rows(circw, lx[circ_scan], ly[circ_scan], lyaw[circ_scan])
    segid = np.concatenate([si + STATIC_ID0, ash.seg_owner])
    circr = np.concatenate([cr, ash.circ_r_m])
    circid = np.concatenate([cid, ash.circ_owner])
    one_sided = np.concatenate([sc.seg_kind[si] != K_WALL, np.ones(len(ash.seg_owner), dtype=bool)])
    exact, eid = cast_rays_batch(spec, nb, seg0, seg1, segid, seg_scan, circ, circr, circid, circ_scan, one_sided)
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


def returns_per_object(hit_id: np.ndarray, ranges_m: np.ndarray, object_ids: np.ndarray) -> np.ndarray:
    """How many of a scan's returns (finite measured ranges) fell on each object: 0 means the
    laser could not see it (occluded, behind the laser, beyond range)."""
    ids, counts = np.unique(hit_id[np.isfinite(ranges_m)], return_counts=True)
    if ids.size == 0:
        return np.zeros(len(object_ids), dtype=np.int64)
    pos = np.clip(np.searchsorted(ids, object_ids), 0, ids.size - 1)
    return np.where(ids[pos] == object_ids, counts[pos], 0).astype(np.int64)


def _stamp_s(ns: int) -> float:
    """Seconds exactly as a reader computes them from a header stamp (sec + 1e-9 nanosec)."""
    return float(ns // 1_000_000_000) + 1e-9 * float(ns % 1_000_000_000)


def simulate_log(out: Path, *, scenario: str = "campus", duration_s: float = 600.0, seed: int = 0,
                 config: SimConfig | None = None, camera: bool = True, preview: Path | None = None,
                 progress: Callable[[float], None] | None = None) -> SimSummary:
    """Simulate ``duration_s`` seconds of ``scenario`` and write a ROS 2 bag (MCAP) at ``out``
    with ``groundtruth.parquet`` inside. Deterministic in its arguments (byte-identical files).
    Refuses an existing, non-empty ``out``; writes to a temporary sibling and renames at the
    end. The arguments win over ``config.scenario/duration_s/seed``; the camera is on when
    ``camera`` and ``config.camera`` both are. ``preview`` gets a PNG of the middle of the log;
    ``progress(fraction)`` is called about every 1 %."""
    cfg = config or SimConfig()
    out = Path(out)
    if scenario not in SCENARIOS:
        raise InputError(f"unknown scenario {scenario!r}; valid: {', '.join(SCENARIOS)}")
    if not np.isfinite(duration_s) or duration_s <= 0:
        raise InputError(f"duration must be positive, got {duration_s}")
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise InputError("output exists and is not empty (choose a new path)", path=out)
    ensure_dir(out.parent)
    try:
        tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", suffix=".partial", dir=out.parent))
    except OSError as e:
        raise InputError(f"cannot write here ({e.strerror})", path=out.parent) from None
    try:
        bag_dir = tmp / out.name
        preview_tmp = tmp / "preview.png" if preview is not None else None
        summary = _run(bag_dir, scenario, float(duration_s), int(seed), cfg, camera, preview_tmp, progress)
        if out.exists():
            out.rmdir()
        os.replace(bag_dir, out)
        if preview is not None and preview_tmp.exists():
            Path(preview).parent.mkdir(parents=True, exist_ok=True)
            shutil.move(str(preview_tmp), str(preview))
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
    if camera and cfg.camera:
        from trackstamp.sim.camera import Renderer, agent_looks

        renderer = Renderer(world.scene, traffic, cfg, b_T_c, rngs[5])
    n_scans = int(np.floor(duration_s * spec.rate_hz - 1e-9)) + 1
    scan_ns = T0_NS + np.round(np.arange(n_scans) * 1e9 / spec.rate_hz).astype(np.int64)
    cam_period_ns = int(round(1e9 / cfg.camera_rate_hz))
    n_images = int(np.floor((duration_s * 1e9 - 20_000_000) / cam_period_ns)) + 1 if renderer else 0
    img_ns = T0_NS + 20_000_000 + cam_period_ns * np.arange(max(n_images, 0), dtype=np.int64)
    events = [(int(t), 0, k) for k, t in enumerate(scan_ns)] + [(int(t), 1, j) for j, t in enumerate(img_ns)]
    events.sort()
    # the preview shows a busy moment: from mid-log on, the first scan with 3 agents close ahead
    preview_t_ns = T0_NS + int(0.5 * duration_s * 1e9)
    preview_late_ns = T0_NS + int(0.9 * duration_s * 1e9)

    gt_parts: list[dict[str, np.ndarray]] = []
    gt_t: list[np.ndarray] = []
    seen: dict[int, int] = {}
    state = {"last_base": None, "last_t": 0.0, "next_progress": 0.0, "preview_done": preview is None}
    pool = _render_pool(renderer, cfg.render_workers)
    pending: deque = deque()
    window_steps = max(1, int(round(0.6 / SIM_DT_S)))

    def write_window(bag: BagWriter, batch, scans, jobs) -> None:
        k_scan = 0
        win_rows: list[dict[str, np.ndarray]] = []
        win_t: list[np.ndarray] = []
        for t_ns, typ, idx, snap, base in batch:
            t = (t_ns - T0_NS) * 1e-9
            if typ == 0:
                last_base = state["last_base"]
                if last_base is None:
                    v_true, w_true, dt = 0.0, 0.0, 0.0
                else:
                    dt = t - state["last_t"]
                    v_true, w_true = ego_mod.wheel_motion(last_base, base, dt)
                pose, vm, wm = odom.update(dt, max(v_true, 0.0), w_true)
                state["last_base"], state["last_t"] = base, t
                bag.write_odom(t_ns, pose, vm, wm, tuple(odom.var), (cfg.odom_speed_noise_mps ** 2,
                                                                   cfg.odom_yaw_rate_noise_radps ** 2))
                bag.write_scan(t_ns, scans.ranges_m[k_scan], spec.angle_min_rad, spec.angle_increment_rad,
                               1.0 / spec.rate_hz, spec.min_range_m, spec.max_range_m)
                rows = groundtruth_rows(world, snap, base)
                rows["n_returns"] = returns_per_object(scans.hit_id[k_scan], scans.ranges_m[k_scan],
                                                       rows["object_id"])
                win_rows.append(rows)
                win_t.append(np.full(len(rows["object_id"]), _stamp_s(t_ns)))
                for oid, kd in zip(rows["object_id"].tolist(), rows["kind"].tolist(), strict=True):
                    seen.setdefault(oid, kd)
                busy = int(np.sum((rows["x_m"] > 3) & (rows["x_m"] < 30) & (np.abs(rows["y_m"]) < 15)))
                if not state["preview_done"] and t_ns >= preview_t_ns and (busy >= 3 or t_ns >= preview_late_ns
                                                                           or t_ns >= scan_ns[-1]):
                    from trackstamp.sim.preview import write_preview

                    write_preview(preview, world, snap, base, scans, k_scan, rows, renderer)
                    state["preview_done"] = True
                k_scan += 1
            else:
                job = jobs[idx]
                jpeg = job.result() if hasattr(job, "result") else job
                bag.write_image(t_ns, jpeg)
                bag.write_camera_info(t_ns, renderer.camera_model)
            if progress is not None and t >= state["next_progress"] * duration_s:
                progress(min(1.0, t / duration_s))
                state["next_progress"] += 0.01
        if win_rows:  # one compact block per window keeps memory small over long logs
            gt_parts.append({k: np.concatenate([r[k] for r in win_rows]) for k in win_rows[0]})
            gt_t.append(np.concatenate(win_t))

    prev = traffic.snapshot()
    ev = 0
    try:
        with BagWriter(bag_dir, camera=renderer is not None) as bag:
            bag.write_tf_static(T0_NS, b_T_l, b_T_c if renderer else None)
            while ev < len(events):
                # advance the traffic by a window, collecting the events inside it
                batch: list[tuple[int, int, int, Snapshot, Pose2D]] = []
                jobs: dict[int, object] = {}
                for _ in range(window_steps):
                    traffic.step()
                    cur = traffic.snapshot()
                    while ev < len(events) and (events[ev][0] - T0_NS) * 1e-9 < cur.t_s - 1e-12:
                        t_ns, typ, idx = events[ev]
                        ev += 1
                        snap = interpolate(prev, cur, (t_ns - T0_NS) * 1e-9)
                        base = ego_base_pose(snap, traffic)
                        batch.append((t_ns, typ, idx, snap, base))
                        if typ == 1:
                            t = (t_ns - T0_NS) * 1e-9
                            looks = agent_looks(traffic, snap)
                            jobs[idx] = (pool.submit(_render_job, snap, base, t, looks) if pool is not None
                                         else renderer.render_jpeg(snap, base, t, looks))
                    prev = cur
                    if ev >= len(events):
                        break
                scan_items = [b for b in batch if b[1] == 0]
                scans = make_scans(world, [b[3] for b in scan_items], [b[4] for b in scan_items]) if scan_items else None
                pending.append((batch, scans, jobs))
                while len(pending) > 16:  # let the render workers run ahead
                    write_window(bag, *pending.popleft())
            while pending:
                write_window(bag, *pending.popleft())
            counts = dict(bag.counts)
    finally:
        if pool is not None:
            pool.shutdown(wait=True, cancel_futures=True)
    df = _groundtruth_frame(gt_parts, gt_t)
    _write_groundtruth(df, bag_dir / "groundtruth.parquet")
    if progress is not None:
        progress(1.0)
    n_agents = {lab: sum(1 for k in seen.values() if k == kd) for kd, lab in LABEL_OF_KIND.items()}
    log.info("simulated %s: %d scans, %d images, agents %s", scenario, counts.get("/scan", 0),
             counts.get("/camera/image/compressed", 0), n_agents)
    return SimSummary(bag_dir, counts.get("/scan", 0), counts.get("/camera/image/compressed", 0), n_agents,
                      duration_s)


_WORKER_RENDERER = None


def _init_render_worker(renderer) -> None:
    global _WORKER_RENDERER
    _WORKER_RENDERER = renderer


def _render_job(snap: Snapshot, base: Pose2D, t_s: float, looks: dict) -> bytes:
    return _WORKER_RENDERER.render_jpeg(snap, base, t_s, looks)


def _render_pool(renderer, n_workers: int):
    """Worker processes rendering camera frames while this process casts the laser. Each
    frame's randomness depends only on its stamp, so the output does not depend on the number
    of workers. Forked where that is safe (Python < 3.12 warns about forking threaded
    processes), else spawned with the renderer pickled once per worker."""
    if renderer is None or n_workers <= 0:
        return None
    methods = multiprocessing.get_all_start_methods()
    method = "fork" if ("fork" in methods and sys.version_info < (3, 12)) else "spawn"
    return ProcessPoolExecutor(max_workers=n_workers, mp_context=multiprocessing.get_context(method),
                               initializer=_init_render_worker, initargs=(renderer,))


def _groundtruth_frame(parts: list[dict[str, np.ndarray]], ts: list[np.ndarray]) -> pd.DataFrame:
    cols = ("object_id", "kind", "x_m", "y_m", "yaw_rad", "length_m", "width_m", "speed_mps", "n_returns")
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
        "n_returns": cat["n_returns"].astype(np.int64),
    })


def _write_groundtruth(df: pd.DataFrame, path: Path) -> None:
    try:
        from trackstamp.io.groundtruth import write_groundtruth
    except ImportError:  # the io package is written in parallel; Contract 2 by hand
        df.to_parquet(path, index=False)
        return
    write_groundtruth(df, path)


__all__ = ["SCENARIOS", "SimSummary", "simulate_log", "scenario_names", "BIKE", "CAR", "PED"]
