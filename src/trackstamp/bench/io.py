"""Log-reading throughput: our Frame stream against plain rosbags deserialisation (the peer)."""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

from trackstamp.bench.core import BenchResult, register
from trackstamp.io.logsource import open_any_reader
from trackstamp.io.rosbag import open_log


def _peer_read(path: Path, topics: tuple[str, ...]) -> tuple[float, int, int]:
    """Deserialise every scan, pose and image message with AnyReader alone."""
    t0 = time.perf_counter()
    reader = open_any_reader(path)
    n_scan = n_img = 0
    try:
        conns = [c for c in reader.connections if c.topic in topics]
        for conn, _, raw in reader.messages(connections=conns):
            reader.deserialize(raw, conn.msgtype)
            if conn.msgtype.endswith("LaserScan"):
                n_scan += 1
            elif "Image" in conn.msgtype:
                n_img += 1
    finally:
        reader.close()
    return time.perf_counter() - t0, n_scan, n_img


def _our_read(path: Path, decode: bool) -> tuple[float, int, int]:
    t0 = time.perf_counter()
    n_scan = n_img = 0
    with open_log(path) as lg:
        for frame in lg.frames():
            n_scan += 1
            if frame.image is not None:
                n_img += 1
                if decode:
                    frame.image.decode()
    return time.perf_counter() - t0, n_scan, n_img


@register("io.read")
def bench_read(quick: bool) -> list[BenchResult]:
    from trackstamp.sim import simulate_log

    duration = 20.0 if quick else 60.0
    with tempfile.TemporaryDirectory() as tmp:
        log_path = Path(tmp) / "log"
        simulate_log(log_path, scenario="campus", duration_s=duration, seed=11, camera=True)
        topics = ("/scan", "/odom", "/camera/image/compressed")
        peer_s, peer_scans, peer_imgs = min((_peer_read(log_path, topics) for _ in range(2)), key=lambda r: r[0])
        ours_s, n_scans, n_imgs = min((_our_read(log_path, decode=False) for _ in range(2)), key=lambda r: r[0])
        dec_s, _, _ = _our_read(log_path, decode=True)
    ours_rate = n_scans / ours_s
    peer_rate = peer_scans / peer_s
    return [
        BenchResult("io.read", "scan frames read (pose interpolated, images attached)", "scans/s", ours_rate,
                    "rosbags AnyReader deserialise", peer_rate, target=37.5 * 10),
        BenchResult("io.read", "image messages read", "images/s", n_imgs / ours_s,
                    "rosbags AnyReader deserialise", peer_imgs / peer_s),
        BenchResult("io.read", "frames with images decoded to RGB", "images/s", n_imgs / dec_s, None, None,
                    target=5.0 * 10),
    ]
