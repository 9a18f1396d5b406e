"""The command line: a thin typer shell over the library (Contract 4).

Bad input (InputError, bad options) prints one line on stderr and exits 2; nothing below this
module prints. Long work shows rich progress on stderr unless ``--quiet``.
"""

from __future__ import annotations

import json
import logging
import sys
from contextlib import contextmanager
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console
from rich.logging import RichHandler
from rich.table import Table

from trackstamp import __version__
from trackstamp.config import TrackstampConfig, load_config
from trackstamp.errors import InputError

app = typer.Typer(
    name="trackstamp",
    help=(
        "Track-based self-supervised classification of dynamic obstacles (bike, pedestrian, car)\n"
        "from a 2D laser and a camera, after Katz et al.\n\n"
        "Examples:\n\n"
        "  trackstamp demo --out demo_out\n\n"
        "  trackstamp simulate --out campus_log --duration-s 120 --seed 3\n\n"
        "  trackstamp inspect campus_log\n\n"
        "  trackstamp inspect my.bag --scan-topic /front/scan --pose-topic /odometry\n\n"
        "  trackstamp bench --quick --json bench.json\n\n"
        "  trackstamp dump-config > my_config.yaml"
    ),
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)

err_console = Console(stderr=True)
out_console = Console(width=None if sys.stdout.isatty() else 160)
_state = {"quiet": False}


def _version(value: bool) -> None:
    if value:
        typer.echo(f"trackstamp {__version__}")
        raise typer.Exit()


@app.callback()
def main(
    version: Annotated[bool, typer.Option("--version", callback=_version, is_eager=True,
                                          help="Print the version and exit.")] = False,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="No progress bars or info logs.")] = False,
    verbose: Annotated[bool, typer.Option("--verbose", "-v", help="Debug logs.")] = False,
) -> None:
    """trackstamp command line."""
    _state["quiet"] = quiet
    level = logging.WARNING if quiet else (logging.DEBUG if verbose else logging.INFO)
    logging.basicConfig(level=level, format="%(message)s", datefmt="[%X]", force=True,
                        handlers=[RichHandler(console=err_console, show_path=False)])
    for noisy in ("motmetrics", "matplotlib", "PIL", "numba"):
        logging.getLogger(noisy).setLevel(logging.WARNING)


def fail(message: str) -> typer.Exit:
    """One line on stderr, exit status 2."""
    err_console.print(f"error: {message}", markup=False, highlight=False, soft_wrap=True)
    return typer.Exit(code=2)


@contextmanager
def input_errors():
    """Turn InputError, and an OSError on a path the user gave (an output folder that cannot be made,
    no permission, a full disk), into one line on stderr and exit status 2."""
    try:
        yield
    except InputError as e:
        raise fail(str(e)) from None
    except OSError as e:
        where = f"{e.filename}: " if e.filename else ""
        raise fail(f"{where}cannot read or write here ({e.strerror or e})") from None


@contextmanager
def progress_bar(description: str, total: float | None = 1.0):
    """A rich progress bar on stderr (or nothing with --quiet); yields ``update(fraction)``."""
    if _state["quiet"]:
        yield lambda _fraction: None
        return
    from rich.progress import (
        BarColumn,
        Progress,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    with Progress(TextColumn("{task.description}"), BarColumn(), TextColumn("{task.percentage:>3.0f}%"),
                  TimeElapsedColumn(), TimeRemainingColumn(), console=err_console, transient=True) as prog:
        task = prog.add_task(description, total=total)
        yield lambda fraction: prog.update(task, completed=fraction * (total or 1.0))


def _config(path: Path | None) -> TrackstampConfig:
    with input_errors():
        return load_config(path)


def _with_topics(cfg: TrackstampConfig, scan_topic: str | None, pose_topic: str | None,
                 image_topic: str | None) -> TrackstampConfig:
    over = {k: v for k, v in (("scan", scan_topic), ("pose", pose_topic), ("image", image_topic)) if v}
    return cfg.updated({"reader": {"topics": over}}) if over else cfg


ScanTopic = Annotated[str | None, typer.Option("--scan-topic", help="Laser topic (default /scan).")]
PoseTopic = Annotated[str | None, typer.Option("--pose-topic", help="Ego pose topic (Odometry or PoseStamped).")]
ImageTopic = Annotated[str | None, typer.Option("--image-topic", help="Camera image topic.")]
ConfigOpt = Annotated[Path | None, typer.Option("--config", help="YAML file overriding the defaults.")]


@app.command("dump-config")
def dump_config(config: ConfigOpt = None) -> None:
    """Print the (default, or given) configuration as YAML.

    Example: trackstamp dump-config > my.yaml
    """
    typer.echo(_config(config).to_yaml(), nl=False)


@app.command()
def inspect(
    log: Annotated[Path, typer.Argument(help="ROS 1 .bag, ROS 2 bag folder or .mcap file.")],
    scan_topic: ScanTopic = None,
    pose_topic: PoseTopic = None,
    image_topic: ImageTopic = None,
    config: ConfigOpt = None,
    json_out: Annotated[bool, typer.Option("--json", help="Print JSON instead of tables.")] = False,
) -> None:
    """Topics, types, counts, rates, duration, and how they map onto Contract 1.

    Example: trackstamp inspect my.bag --scan-topic /front/scan
    """
    from trackstamp.io.inspect import inspect_log

    cfg = _with_topics(_config(config), scan_topic, pose_topic, image_topic)
    with input_errors():
        info = inspect_log(log, cfg.reader)
    if json_out:
        typer.echo(json.dumps(info.to_json(), indent=2))
        if info.problems:
            raise fail(info.problems[0])
        return
    out_console.print(f"[bold]{info.path}[/]  ({info.kind}, {info.duration_s:.1f} s)")
    t = Table("topic", "type", "count", "rate [Hz]")
    for ti in info.topics:
        t.add_row(ti.topic, ti.msgtype, str(ti.count), f"{ti.rate_hz:.1f}")
    out_console.print(t)
    r = Table("Contract 1 role", "topic", "status", "what the pipeline does")
    for ri in info.roles:
        r.add_row(ri.role, ri.topic or "-", "[green]ok[/]" if ri.status == "ok" else "[yellow]missing[/]",
                  ri.consequence)
    out_console.print(r)
    if info.problems:
        raise fail(info.problems[0])


@app.command()
def simulate(
    out: Annotated[Path, typer.Option("--out", help="Bag folder to write (must not exist or be empty).")],
    scenario: Annotated[str, typer.Option(help="campus | crowded | design")] = "campus",
    duration_s: Annotated[float, typer.Option("--duration-s", help="Length of the log [s].")] = 600.0,
    seed: Annotated[int, typer.Option(help="Random seed.")] = 0,
    config: ConfigOpt = None,
    no_camera: Annotated[bool, typer.Option("--no-camera", help="Laser only.")] = False,
    preview: Annotated[Path | None, typer.Option("--preview", help="Also draw one moment to this PNG.")] = None,
) -> None:
    """Write a simulated street log (ROS 2 bag, MCAP) with groundtruth.parquet inside.

    Example: trackstamp simulate --out campus_log --duration-s 120 --seed 3 --preview campus.png
    """
    from trackstamp.sim import simulate_log

    cfg = _config(config)
    if duration_s <= 0:
        raise fail(f"--duration-s must be positive, got {duration_s}")
    with input_errors(), progress_bar(f"simulating {scenario}") as update:
        summary = simulate_log(out, scenario=scenario, duration_s=duration_s, seed=seed, config=cfg.sim,
                               camera=not no_camera, preview=preview, progress=update)
    typer.echo(f"wrote {summary.out} ({summary.n_scans} scans, {summary.n_images} images)")


GtOpt = Annotated[Path | None, typer.Option("--groundtruth", help="Contract 2 ground truth (parquet/csv).")]
ProfileOpt = Annotated[Path | None, typer.Option("--profile", help="Design profile JSON (default: shipped).")]


def _profile(path: Path | None):
    from trackstamp.learning.profile import DesignProfile, load_default_profile

    with input_errors():
        return load_default_profile() if path is None else DesignProfile.from_json(path)


@app.command("run")
def run_cmd(
    log: Annotated[Path, typer.Argument(help="ROS 1 .bag, ROS 2 bag folder or .mcap file.")],
    out: Annotated[Path, typer.Option("--out", help="Output folder (Contract 3).")] = Path("trackstamp_out"),
    profile: ProfileOpt = None,
    groundtruth: GtOpt = None,
    config: ConfigOpt = None,
    model: Annotated[Path | None, typer.Option("--model", help="Use the trained models of this folder "
                                                              "(a previous run's model/) instead of training.")] = None,
    scan_topic: ScanTopic = None,
    pose_topic: PoseTopic = None,
    image_topic: ImageTopic = None,
    no_camera: Annotated[bool, typer.Option("--no-camera", help="Ignore images: laser only.")] = False,
    overwrite: Annotated[bool, typer.Option("--overwrite", help="Replace a non-empty output folder.")] = False,
    online: Annotated[bool, typer.Option("--online", help="Retrain the classifiers in the background as "
                                                          "tracks complete (see the config's online section).")] = False,
) -> None:
    """The whole pipeline on one log: tracks, self-supervised labels, classifiers, outputs.

    Examples:

      trackstamp run campus_log --out run1 --groundtruth campus_log/groundtruth.parquet

      trackstamp run my.bag --scan-topic /front/scan --pose-topic /odometry --out run2

      trackstamp run other_log --model run1/model --out run3
    """
    from trackstamp.evaluation.run_metrics import evaluate_run_dir
    from trackstamp.experiments.run_report import write_run_report
    from trackstamp.pipeline.run import run_log

    cfg = _with_topics(_config(config), scan_topic, pose_topic, image_topic)
    prof = _profile(profile)
    if groundtruth is None and (log / "groundtruth.parquet").is_file():
        groundtruth = log / "groundtruth.parquet"
    if online:
        from trackstamp.pipeline.online import run_online

        if model is not None:
            raise fail("--online trains its own models; it cannot take --model")
        with input_errors(), progress_bar(f"running online on {log.name}") as update:
            res = run_online(log, out, config=cfg, profile=prof, progress=update, use_camera=not no_camera,
                             overwrite=overwrite, groundtruth=groundtruth)
        typer.echo(f"wrote {out}: {len(res['retrains'])} retrainings in the background")
        return
    with input_errors(), progress_bar(f"running on {log.name}") as update:
        summary = run_log(log, out, config=cfg, profile=prof, groundtruth=groundtruth, model_dir=model,
                          use_camera=not no_camera, progress=update, reporter=write_run_report,
                          evaluator=evaluate_run_dir, overwrite=overwrite)
    _print_run_summary(summary)


def _print_run_summary(summary) -> None:
    t = Table("run", "value")
    t.add_row("output", str(summary.out_dir))
    t.add_row("scans", str(summary.n_frames))
    t.add_row("tracks (persistent)", f"{summary.n_tracks} ({summary.n_persistent})")
    t.add_row("samples (with ROI)", f"{summary.n_samples} ({summary.n_samples_with_roi})")
    t.add_row("track labels", ", ".join(f"{k} {v}" for k, v in summary.label_counts.items()))
    t.add_row("time", f"{summary.timings_s.get('total_s', 0.0):.1f} s")
    if summary.metrics:
        m = summary.metrics
        for key, name in (("tracking", "all tracks"), ("tracking_confirmed", "persistent tracks")):
            mov = (m.get(key) or {}).get("moving") or {}
            if mov.get("mota") is not None:
                t.add_row(f"MOTA / IDF1, moving objects ({name})", f"{mov['mota']:.3f} / {mov['idf1']:.3f}")
        ul = m["labels"]["moving_persistent"]["accuracy"]
        if ul is not None:
            t.add_row("unsupervised label accuracy", f"{100 * ul:.2f} %")
        for name in ("persistent", "general"):
            acc = m["samples"][name]["fused"]["accuracy"]
            if acc is not None:
                t.add_row(f"sample accuracy ({name})", f"{100 * acc:.2f} %")
    for n in summary.notes:
        t.add_row("note", n)
    out_console.print(t)


@app.command()
def evaluate(
    run_dir: Annotated[Path, typer.Argument(help="Output folder of 'trackstamp run'.")],
    groundtruth: Annotated[Path, typer.Option("--groundtruth", help="Contract 2 ground truth.")],
    config: ConfigOpt = None,
    max_range_m: Annotated[float | None, typer.Option("--max-range-m", help="Evaluate within this range.")] = None,
    fov_deg: Annotated[float | None, typer.Option("--fov-deg", help="Evaluate within this field of view "
                                                                    "(e.g. 80 for KITTI's camera).")] = None,
) -> None:
    """Tracking (CLEAR MOT), persistency, labelling and classification figures → metrics.json.

    Example: trackstamp evaluate run1 --groundtruth campus_log/groundtruth.parquet --max-range-m 30
    """
    from trackstamp.evaluation.run_metrics import evaluate_run_dir
    from trackstamp.io.groundtruth import read_groundtruth
    from trackstamp.io.outputs import write_json

    cfg = _config(config)
    over = {k: v for k, v in (("max_range_m", max_range_m), ("fov_deg", fov_deg)) if v is not None}
    with input_errors():
        if over:
            cfg = cfg.updated({"evaluation": over})
        gt = read_groundtruth(groundtruth)
        metrics = evaluate_run_dir(run_dir, gt, cfg)
        write_json(metrics, run_dir / "metrics.json")
    t = Table("figure", "value")
    blocks = [(f"{obj}, {hyp}", metrics[key][sub]) for key, hyp in (("tracking", "all tracks"),
              ("tracking_confirmed", "persistent tracks")) for sub, obj in (("all", "all objects"),
                                                                            ("moving", "moving objects"))]
    for name, block in blocks:
        if block:
            t.add_row(f"MOTA / MOTP / IDF1 ({name})",
                      f"{block['mota']:.3f} / {block['motp']:.3f} / {block['idf1']:.3f}")
    acc = metrics["labels"]["moving_persistent"]["accuracy"]
    t.add_row("unsupervised label accuracy", "-" if acc is None else f"{100 * acc:.2f} %")
    for name in ("persistent", "general"):
        a = metrics["samples"][name]["fused"]["accuracy"]
        t.add_row(f"sample accuracy ({name})", "-" if a is None else f"{100 * a:.2f} %")
    out_console.print(t)
    typer.echo(f"wrote {run_dir / 'metrics.json'}")


@app.command()
def design(
    logs: Annotated[list[Path], typer.Argument(help="Annotated design logs.")],
    groundtruth: Annotated[list[Path] | None, typer.Option("--groundtruth", help="Ground truth of each log, "
                                                         "in the same order (default: inside each bag).")] = None,
    out: Annotated[Path, typer.Option("--out", help="Profile JSON to write.")] = Path("profile.json"),
    config: ConfigOpt = None,
    bootstrap: ProfileOpt = None,
) -> None:
    """Learn the design profile (feature subset, prototypes, HMM matrix, fusion weights).

    Example: trackstamp design design_log --out my_profile.json
    """
    from trackstamp.pipeline.design import design_profile

    cfg = _config(config)
    gts = list(groundtruth or [])
    if not gts:
        gts = [p / "groundtruth.parquet" for p in logs]
    if len(gts) != len(logs):
        raise fail(f"{len(logs)} logs but {len(gts)} --groundtruth files")
    from trackstamp.learning.profile import default_profile_path
    from trackstamp.tracking.persistency import DEFAULT_TRANSITION_MATRIX

    if bootstrap is not None or default_profile_path().is_file():
        a0 = _profile(bootstrap).transition_array()
    else:
        a0 = DEFAULT_TRANSITION_MATRIX
    with input_errors(), progress_bar("learning the design profile") as update:
        prof = design_profile(logs, gts, cfg, a0, progress=update)
        prof.to_json(out)
    typer.echo(f"wrote {out}: subset {', '.join(prof.feature_subset)}")


PAPER_FIGURES = {
    "unsupervised label accuracy": "92.81 % (design) / 96.22 % (in CV)",
    "sample accuracy (persistent), laser": "94.51 % (SVM, UL)",
    "sample accuracy (persistent), vision": "92.95 % (LogitBoost, UL)",
    "sample accuracy (persistent), fused": "96.49 %",
    "sample accuracy (general), fused": "95.78 %",
}


@app.command()
def demo(
    out: Annotated[Path, typer.Option("--out", help="Folder for the log, the run and the report.")] = Path("demo_out"),
    duration_s: Annotated[float, typer.Option("--duration-s", help="Simulated minutes x 60.")] = 600.0,
    seed: Annotated[int, typer.Option(help="Simulator seed (never a design seed).")] = 2026,
    config: ConfigOpt = None,
    overwrite: Annotated[bool, typer.Option("--overwrite", help="Replace an existing demo folder.")] = False,
) -> None:
    """Simulate the default campus scenario, run the pipeline, evaluate, and compare with the paper.

    Example: trackstamp demo --out demo_out
    """
    from trackstamp.evaluation.run_metrics import evaluate_run_dir
    from trackstamp.experiments.run_report import write_run_report
    from trackstamp.pipeline.run import run_log
    from trackstamp.sim import simulate_log

    cfg = _config(config)
    sim_cfg = cfg.sim.model_copy(update={"camera_width_px": min(cfg.sim.camera_width_px, 640),
                                         "camera_height_px": min(cfg.sim.camera_height_px, 512)})
    log_dir, run_dir = out / "log", out / "run"
    with input_errors():
        if out.exists() and any(out.iterdir()):
            if not overwrite:
                raise InputError("demo folder exists and is not empty (use --overwrite)", path=out)
            import shutil

            shutil.rmtree(log_dir, ignore_errors=True)
        with progress_bar("simulating 'campus'") as update:
            simulate_log(log_dir, scenario="campus", duration_s=duration_s, seed=seed, config=sim_cfg,
                         progress=update)
        with progress_bar("running the pipeline") as update:
            summary = run_log(log_dir, run_dir, config=cfg, profile=_profile(None),
                              groundtruth=log_dir / "groundtruth.parquet", progress=update,
                              reporter=write_run_report, evaluator=evaluate_run_dir, overwrite=True)
    _print_run_summary(summary)
    m = summary.metrics or {}
    t = Table("figure", "trackstamp", "paper")
    acc = m.get("labels", {}).get("moving_persistent", {}).get("accuracy")
    t.add_row("unsupervised label accuracy", "-" if acc is None else f"{100 * acc:.2f} %",
              PAPER_FIGURES["unsupervised label accuracy"])
    for name in ("persistent", "general"):
        blk = m.get("samples", {}).get(name, {})
        for sensor in ("laser", "vision", "fused"):
            key = f"sample accuracy ({name}), {sensor}"
            if key in PAPER_FIGURES:
                a = blk.get(sensor, {}).get("accuracy")
                t.add_row(key, "-" if a is None else f"{100 * a:.2f} %", PAPER_FIGURES[key])
    out_console.print(t)
    typer.echo(f"report: {run_dir / 'report.md'}")


@app.command()
def reproduce(
    out: Annotated[Path, typer.Option("--out", help="Folder for report.md, figures/ and results.json.")] = Path(
        "reproduce_out"),
    quick: Annotated[bool, typer.Option("--quick", help="Fewer and shorter logs (about 3 minutes).")] = False,
    config: ConfigOpt = None,
) -> None:
    """The paper's tables and figures on held-out simulated logs, ours beside theirs.

    Examples:

      trackstamp reproduce --quick --out quick_report

      trackstamp reproduce --out full_report
    """
    from trackstamp.experiments.reproduce import reproduce as run_reproduce
    from trackstamp.experiments.reproduce import summary_rows

    cfg = _config(config)
    with input_errors(), progress_bar("reproducing the paper") as update:
        results = run_reproduce(out, quick=quick, config=cfg, progress=update)
    t = Table("figure", "trackstamp", "paper")
    for row in summary_rows(results, cfg.clustering.fig6_feature_set):
        t.add_row(*row)
    out_console.print(t)
    typer.echo(f"report: {out / 'report.md'}")


@app.command()
def bench(
    quick: Annotated[bool, typer.Option("--quick", help="Small sizes, a few seconds each.")] = False,
    json_path: Annotated[Path | None, typer.Option("--json", help="Write the results as JSON.")] = None,
    only: Annotated[list[str] | None, typer.Option("--only", help="Run benchmarks whose name contains this.")] = None,
) -> None:
    """Speed and memory benchmarks, each against its peer where there is one.

    Example: trackstamp bench --quick --json bench.json
    """
    from trackstamp.bench import run_all
    from trackstamp.io.atomic import write_text_atomic

    if json_path is not None and not json_path.resolve().parent.is_dir():
        raise fail(f"{json_path}: cannot write here (no folder {json_path.parent})")
    with input_errors(), progress_bar("benchmarks", total=None) as _update:
        results = run_all(quick, only, progress=lambda name: logging.getLogger("trackstamp.bench").info(name))
    def fmt(v: float | None) -> str:
        return "-" if v is None else f"{v:.4g}"

    t = Table("name", "metric", "unit", "ours", "peer", "peer value", "ratio", "target", "meets")
    for r in results:
        t.add_row(r.name, r.metric, r.unit, fmt(r.ours), r.peer or "-", fmt(r.peer_value), fmt(r.ratio),
                  fmt(r.target), "-" if r.meets is None else ("yes" if r.meets else "no"))
    out_console.print(t)
    if json_path is not None:
        with input_errors():
            write_text_atomic(json_path, json.dumps([r.to_json() for r in results], indent=2))


def run() -> None:  # pragma: no cover - console entry point wrapper
    try:
        app()
    except KeyboardInterrupt:
        sys.exit(130)


if __name__ == "__main__":  # pragma: no cover
    run()
