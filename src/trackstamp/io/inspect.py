"""What a log holds and how it maps onto Contract 1 (``trackstamp inspect``)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from trackstamp.config import ReaderConfig
from trackstamp.errors import InputError
from trackstamp.io.logsource import log_kind, open_any_reader
from trackstamp.io.rosbag import LogReader


@dataclass(frozen=True)
class TopicInfo:
    topic: str
    msgtype: str
    count: int
    rate_hz: float


@dataclass(frozen=True)
class RoleInfo:
    role: str
    topic: str | None
    status: str  # "ok" | "missing"
    consequence: str


@dataclass(frozen=True)
class LogInfo:
    path: Path
    kind: str
    duration_s: float
    start_s: float
    topics: list[TopicInfo]
    roles: list[RoleInfo]
    problems: list[str] = field(default_factory=list)

    def to_json(self) -> dict:
        return {
            "path": str(self.path), "kind": self.kind, "duration_s": self.duration_s,
            "start_s": self.start_s,
            "topics": [t.__dict__ for t in self.topics],
            "roles": [r.__dict__ for r in self.roles],
            "problems": self.problems,
        }


def inspect_log(path: Path | str, config: ReaderConfig | None = None) -> LogInfo:
    """Topics, types, counts, rates and the Contract 1 roles. Raises InputError when the log
    cannot be opened; a missing laser topic is reported as a problem, not raised."""
    path = Path(path)
    cfg = config or ReaderConfig()
    kind = log_kind(path)
    reader = open_any_reader(path)
    try:
        duration = reader.duration * 1e-9
        start = reader.start_time * 1e-9
        counts: dict[tuple[str, str], int] = {}
        for c in reader.connections:
            counts[(c.topic, c.msgtype)] = counts.get((c.topic, c.msgtype), 0) + c.msgcount
        topics = [TopicInfo(t, m, n, n / duration if duration > 0 else 0.0)
                  for (t, m), n in sorted(counts.items())]
    finally:
        reader.close()
    tp = cfg.topics
    problems: list[str] = []
    roles: list[RoleInfo] = []
    try:
        with LogReader(path, cfg) as lg:
            r = lg.roles
            cal = lg.calibration
            roles.append(RoleInfo("laser", r.laser.topic, "ok", "motion detection, tracking, stamps"))
            if r.pose_kind in ("odometry", "pose"):
                roles.append(RoleInfo("ego pose", r.pose.topic, "ok", f"{r.pose.msgtype}, interpolated to each scan"))
            elif r.pose_kind == "tf":
                roles.append(RoleInfo("ego pose", r.tf.topic, "ok", f"TF {tp.odom_frame}->{tp.base_frame}"))
            else:
                roles.append(RoleInfo("ego pose", None, "missing", "ego-motion estimated by registering scans"))
            roles.append(RoleInfo("static transforms", tp.tf_static if r.tf_static else None,
                                  "ok" if cal.laser_mount_known else "missing",
                                  "laser mount from tf_static" if cal.laser_mount_known
                                  else f"no {tp.base_frame}->laser: identity laser mount assumed"))
            if r.image is not None:
                roles.append(RoleInfo("image", r.image.topic, "ok", r.image.msgtype))
            else:
                roles.append(RoleInfo("image", None, "missing", "laser-only classification"))
            if cal.camera is not None:
                ok = cal.base_T_camera is not None
                roles.append(RoleInfo("camera model", r.camera_info.topic, "ok" if ok else "missing",
                                      f"{cal.camera.width_px}x{cal.camera.height_px}" +
                                      ("" if ok else f"; no {tp.base_frame}->{cal.camera.frame_id} transform: no camera")))
            else:
                roles.append(RoleInfo("camera model", None, "missing",
                                      "no camera: laser-only" if r.image is None else "images unusable without CameraInfo"))
    except InputError as e:
        problems.append(str(e))
    return LogInfo(path, kind, duration, start, topics, roles, problems)
