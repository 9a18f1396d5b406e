"""Opening a path as a log: which kind it is, and a clear error when it is none."""

from __future__ import annotations

from pathlib import Path

from rosbags.highlevel import AnyReader

from trackstamp.errors import InputError


def log_kind(path: Path) -> str:
    """'ros2' (bag folder), 'ros1' (.bag file) or 'mcap' (single .mcap file); InputError otherwise."""
    if not path.exists():
        raise InputError("log not found", path=path)
    if path.is_dir():
        if not (path / "metadata.yaml").is_file():
            raise InputError("folder is not a ROS 2 bag (no metadata.yaml)", path=path)
        return "ros2"
    suffix = path.suffix.lower()
    with path.open("rb") as f:
        head = f.read(13)
    if suffix == ".mcap" or head.startswith(b"\x89MCAP"):
        if not head.startswith(b"\x89MCAP"):
            raise InputError("not an MCAP file (bad magic)", path=path)
        return "mcap"
    if head.startswith(b"#ROSBAG V2.0"):
        return "ros1"
    if suffix == ".bag":
        raise InputError("not a ROS 1 bag (no '#ROSBAG V2.0' header)", path=path)
    raise InputError("not a log: expected a ROS 2 bag folder, a ROS 1 .bag or an .mcap file", path=path)


def open_any_reader(path: Path) -> AnyReader:
    """An opened AnyReader on ``path``. Single MCAP files are read as one-file ROS 2 bags."""
    kind = log_kind(path)
    reader = AnyReader([path])
    try:
        reader.open()
    except Exception as e:  # rosbags raises its own error classes and OS errors for corrupt logs
        detail = str(e).splitlines()[0] if str(e) else type(e).__name__
        raise InputError(f"cannot open {kind} log: {detail}", path=path) from None
    return reader
