"""Simulator throughput: laser scans simulated per second, camera frames rendered per second,
and the real-time factor of a whole log with the camera (no peer: nothing else makes these
logs). Targets from issue 3: 10 simulated minutes without the camera in <= 30 s (750 scans/s),
with the camera in <= 120 s (real-time factor 5)."""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

from trackstamp.bench.core import BenchResult, register


@register("sim.log")
def bench_sim(quick: bool) -> list[BenchResult]:
    from trackstamp.config import SimConfig
    from trackstamp.sim import ego as ego_mod
    from trackstamp.sim import simulate_log
    from trackstamp.sim.camera import Renderer
    from trackstamp.sim.simulate import ego_base_pose, make_world

    laser_s = 8.0 if quick else 60.0
    cam_s = 4.0 if quick else 30.0
    small = SimConfig(camera_width_px=640, camera_height_px=512)
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        s = simulate_log(Path(tmp) / "laser", duration_s=laser_s, seed=21, camera=False)
        laser_wall = time.perf_counter() - t0
        t0 = time.perf_counter()
        simulate_log(Path(tmp) / "cam", duration_s=cam_s, seed=21, config=small)
        cam_wall = time.perf_counter() - t0
    # the renderer alone, one process
    results = []
    for w, h in ((640, 512), (1280, 1024)):
        cfg = SimConfig(camera_width_px=w, camera_height_px=h)
        world, rngs = make_world("campus", 60.0, 22, cfg)
        r = Renderer(world.scene, world.traffic, cfg, ego_mod.base_T_camera(), rngs[5])
        n = 6 if quick else 40
        dt = 0.0
        for _k in range(n):
            for _ in range(5):
                world.traffic.step()
            snap = world.traffic.snapshot()
            base = ego_base_pose(snap, world.traffic)
            t0 = time.perf_counter()
            r.render_jpeg(snap, base, snap.t_s)
            dt += time.perf_counter() - t0
        results.append(BenchResult(f"sim.render_{w}x{h}", f"camera frames rendered and JPEG-encoded ({w}x{h}, "
                                   "one process)", "images/s", n / dt))
    return [
        BenchResult("sim.laser", "laser scans simulated and written (campus, no camera, 0.5 deg)", "scans/s",
                    s.n_scans / laser_wall, target=750.0),
        BenchResult("sim.realtime_camera", "simulated seconds per wall second, campus with camera 640x512 "
                    "(render workers on)", "x real time", cam_s / cam_wall, target=5.0),
        *results,
    ]
