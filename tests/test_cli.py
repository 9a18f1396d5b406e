"""The command line: version, help, dump-config, inspect, and bad input (exit 2, one line)."""

from __future__ import annotations

import subprocess
import sys

import pytest
import yaml

from tests.io.bags import standard_messages, write_ros1, write_ros2
from trackstamp.config import TrackstampConfig


def cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "trackstamp", *args], capture_output=True, text=True,
                          timeout=120)


def assert_one_line_error(res: subprocess.CompletedProcess, *needles: str) -> None:
    assert res.returncode == 2, res.stderr
    assert "Traceback" not in res.stderr
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1, res.stderr
    for n in needles:
        assert n in lines[0], lines[0]


def test_version_and_help():
    res = cli("--version")
    assert res.returncode == 0 and res.stdout.startswith("trackstamp ")
    res = cli("--help")
    assert res.returncode == 0 and "Examples" in res.stdout and "inspect" in res.stdout


def test_dump_config_round_trips(tmp_path):
    res = cli("dump-config")
    assert res.returncode == 0
    data = yaml.safe_load(res.stdout)
    assert TrackstampConfig.model_validate(data) == TrackstampConfig()
    assert data["segmentation"]["distance_threshold_m"] == 0.3
    (tmp_path / "c.yaml").write_text("segmentation:\n  distance_threshold_m: 0.5\n")
    assert yaml.safe_load(cli("dump-config", "--config", str(tmp_path / "c.yaml")).stdout)[
        "segmentation"]["distance_threshold_m"] == 0.5
    (tmp_path / "bad.yaml").write_text("segmentation:\n  distance_threshold_m: -1\n")
    assert_one_line_error(cli("dump-config", "--config", str(tmp_path / "bad.yaml")),
                          "segmentation.distance_threshold_m")


def test_inspect_maps_contract_roles(tmp_path):
    path = write_ros2(tmp_path / "log", standard_messages(n_scans=10))
    res = cli("inspect", str(path), "--json")
    assert res.returncode == 0, res.stderr
    import json

    info = json.loads(res.stdout)
    roles = {r["role"]: r for r in info["roles"]}
    assert roles["laser"]["topic"] == "/scan" and roles["ego pose"]["status"] == "ok"
    assert roles["image"]["status"] == "ok" and roles["camera model"]["status"] == "ok"
    scan = next(t for t in info["topics"] if t["topic"] == "/scan")
    assert scan["count"] == 10 and scan["rate_hz"] == pytest.approx(10.0, rel=0.2)
    res = cli("inspect", str(path))
    assert res.returncode == 0 and "Contract 1 role" in res.stdout


def test_inspect_says_what_is_missing(tmp_path):
    msgs = [m for m in standard_messages(n_scans=5, images=None) if m[0] != "/odom"]
    info = cli("inspect", str(write_ros1(tmp_path / "log.bag", msgs)), "--json")
    import json

    roles = {r["role"]: r for r in json.loads(info.stdout)["roles"]}
    assert roles["ego pose"]["status"] == "missing" and "registering scans" in roles["ego pose"]["consequence"]
    assert roles["image"]["status"] == "missing"


@pytest.mark.parametrize("case", ["missing", "folder", "textbag", "truncated", "nolaser", "wrongtype"])
def test_bad_input_exit_2_one_line(tmp_path, case):
    args: list[str]
    if case == "missing":
        args, needles = [str(tmp_path / "nope.bag")], ["not found"]
    elif case == "folder":
        (tmp_path / "d").mkdir()
        args, needles = [str(tmp_path / "d")], ["not a ROS 2 bag"]
    elif case == "textbag":
        (tmp_path / "x.bag").write_text("just text")
        args, needles = [str(tmp_path / "x.bag")], ["x.bag", "not a ROS 1 bag"]
    elif case == "truncated":
        p = write_ros1(tmp_path / "t.bag", standard_messages(n_scans=20))
        p.write_bytes(p.read_bytes()[:3000])
        args, needles = [str(p)], ["t.bag"]
    elif case == "nolaser":
        p = write_ros2(tmp_path / "log", standard_messages(n_scans=3, images=None))
        args, needles = [str(p), "--scan-topic", "/lidar"], ["topic /lidar", "no laser topic"]
    else:
        p = write_ros2(tmp_path / "log", standard_messages(n_scans=3, images=None))
        args, needles = [str(p), "--scan-topic", "/odom"], ["topic /odom", "Odometry"]
    res = cli("inspect", *args)
    assert_one_line_error(res, *needles)
    if case in ("nolaser", "wrongtype"):
        assert "/odom" in res.stdout  # the topics are still listed, to choose from


@pytest.mark.parametrize("case", ["backwards", "nan_pose"])
def test_run_on_a_broken_log_writes_nothing(tmp_path, case):
    import numpy as np

    if case == "backwards":
        msgs = standard_messages(n_scans=6, images=None, scan_stamps=[0.1, 0.2, 0.3, 0.25, 0.5, 0.6])
        needles = ["topic /scan", "message 3", "backwards"]
    else:
        msgs = standard_messages(n_scans=6, images=None,
                                 pose_fn=lambda k, t: (np.inf if k == 5 else t, 0.0, 0.0))
        needles = ["topic /odom", "message 5", "non-finite pose"]
    log = write_ros2(tmp_path / "log", msgs)
    out = tmp_path / "out"
    res = cli("run", str(log), "--out", str(out))
    assert_one_line_error(res, str(log), *needles)
    assert not out.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["log"]


@pytest.mark.parametrize("command", ["run", "reproduce", "bench"])
def test_unwritable_output_exit_2_one_line(tmp_path, command):
    """An output under a file (not a folder) is the user's mistake: one line naming it, no traceback."""
    blocker = tmp_path / "afile"
    blocker.write_text("x")
    out = blocker / "out"
    if command == "run":
        log = write_ros2(tmp_path / "log", standard_messages(n_scans=3, images=None))
        res = cli("--quiet", "run", str(log), "--out", str(out))
    elif command == "reproduce":
        res = cli("--quiet", "reproduce", "--quick", "--out", str(out))
    else:
        res = cli("--quiet", "bench", "--quick", "--only", "nothing-matches", "--json", str(out / "b.json"))
    assert_one_line_error(res, "afile")
    assert blocker.read_text() == "x"


def test_bad_option_value_names_the_option(tmp_path):
    """A value the config rejects, given on the command line, is one line naming the option."""
    res = cli("--quiet", "evaluate", str(tmp_path), "--groundtruth", str(tmp_path / "gt.parquet"),
              "--max-range-m", "-1")
    assert_one_line_error(res, "evaluation.max_range_m")
