"""Rebuild the shipped design profile (src/trackstamp/data/default_profile.json), reproducibly.

Simulates the ``design`` scenario (its own seed space, used for nothing else), runs
``trackstamp design`` on it and writes the profile into the package. With the default config
the feature subset is chosen by leave-one-log-out transfer (``clustering.subset_selection``),
so give at least two logs; the subsets searched are those of ``clustering.search_features``
(the paper's 9 and the two motion-frame extents; the median range is a covariate appended to
every subset: 2047 subsets, ~3 min on 2 cores) and the one-standard-error rule on the balanced
accuracy (the mean of the class recalls: bikes, ~10 % of the tracks, count as much as cars)
picks among them (``clustering.subset_rule``); ``clustering.forced_features`` (default none)
would be in every subset searched (2**10 = 1024 subsets for one forced feature). Five logs,
not three: with three, near-tied subsets swapped between reruns as the front end changed (the
rule's standard error shrinks with more tracks). The chosen subset's leave-one-log-out scores, per class, are in the profile's
``selection["transfer_scores"]``, and printed. Every random choice is seeded (simulator seeds,
``clustering.random_state``, ``evaluation.random_state``).
The profile stores the class covariances that anchor the EM of unsupervised labels, and
``design_class_stats``: every class's mean and covariance over all stamp features (raw and with
the log features), from which Fig. 6's design-start EM starts on any subset
(``DesignProfile.design_class_gaussians``); a profile without them gives Fig. 6 free EM only.
Usage:

    python tools/make_default_profile.py [--minutes 8] [--logs 5] [--keep DIR] [--out PATH]
    python tools/make_default_profile.py --from PROFILE --restrict FEATURE,FEATURE,... [--out PATH]

``--restrict`` re-makes the profile for that labelling subset (plus its covariates) from its own
design class statistics (``learning.profile.restrict_profile``: no re-streaming); ``--from`` starts
from a stored profile instead of simulating. The shipped profile (session 14) is the one this tool
made at 225e453 (which picked {across, along} + range), restricted to {max_speed, across, along}:

    git show 225e453:src/trackstamp/data/default_profile.json > /tmp/p225.json
    python tools/make_default_profile.py --from /tmp/p225.json --restrict max_speed,across_extent,along_extent

(measured better on the tuning pairs and on 3101/3102 than both the 225e453 profile and this tool
rerun on the session-14 front end; figures in ``learning/unsupervised.py``'s module docstring).

``--out PATH`` writes the profile there instead of the package's (candidate profiles).

``--keep DIR`` simulates the design logs into DIR (or reuses them when DIR already holds them
with the same scenario, seed and duration: the simulator is deterministic), so a rerun after a
change of features or selection only streams them again.

Session 12 (issue 5/7: the shipped profile calls the end-on bike of demo seed 2026, track 723,
pedestrian; every design bike was seen passing: along extent 0.58-1.81 m). Tried, not landed: the
design preset with ``Population.p_bike_ahead`` 0.25 (a quarter of the bike spawns on the ego's lane
ahead of it, followed end-on; sim/simulate.py, off). Its five 8-min logs (seeds 0-4, camera 640x512):
moving bike scans within 30 m seen end-on (|sin aspect| < 0.1) 16 -> 60 % (campus 3201/3202/3401/3402
36 %, the demo 74 %), cars 41 -> 28 % (campus 29), walkers 9 -> 9 % (6); labelled tracks bikes 74 ->
120 (28 with along < 0.5 m), pedestrians 471 -> 469, cars 499 -> 496. The rule then picks {max_speed,
across, along} + median range (leave-one-log-out recall bike 90.0, pedestrian 93.4, car 92.5 %;
{across, along}: bikes 75.8 %); this tool on the old design logs (session 11, LABSPD) picked
{min_num_cells, across, along}. Against the shipped profile ({across, along} + range), same tracked
data (session-10 datasets; labels of the CV folds' training tracks pooled; fast CV by track, laser SVM
/ vision LogitBoost / combined / general / no speed, combined bike recall / bikes called car, %):
tuning 3201/3202 labels 95.0 -> 94.1 (balanced 92.6 -> 93.0, bikes 86.0 -> 89.5, pedestrian -> bike
2 -> 33 fold labels), CV 96.8 / 96.1 / 99.0 / 98.4 / 96.9, 94/1 -> 96.9 / 96.8 / 98.8 / 98.2 / 96.9,
93/2; tuning 3401/3402 labels 94.2 -> 93.9 (balanced 90.9 -> 92.8, bikes 82.0 -> 90.0, pedestrian ->
bike 8 -> 51), CV 94.4 / 96.3 / 97.6 / 97.2 / 96.2, 85/1 -> 94.6 / 96.7 / 98.1 / 97.5 / 96.8, 87/2;
demo relabelled: track 723 pedestrian (P(bike) 0.006) -> bike (0.955), persistent tracks 97.8 -> 95.9
% (pedestrians -> bike 1 -> 7), persistent samples 95.3 -> 97.8 %, bike tracks 91.9 -> 94.6 %. The new
errors are pedestrians whose tracker max_speed spikes to 3.7-13 m/s (5-9 % of the tuning pairs'
pedestrians, 6.6 % of the design set's) with along 0.1-0.4 m: in {max_speed, across, along} they are
end-on bikes. A two-Gaussian bike class (design bikes split at along 0.5 m, label time only, scratch)
gave labels 95.6 / 93.8 on the tuning pairs and the same demo figures: not built; a tighter anchor
(``prior_share`` 1.0 / 2.0) 94.6 / 95.1 and 94.0 / 93.8. What would separate
them: a speed less prone to spikes, or a viewing-aspect covariate (a stamp feature, not here).
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

from trackstamp.config import TrackstampConfig
from trackstamp.learning.profile import DesignProfile, restrict_profile
from trackstamp.pipeline.design import design_profile
from trackstamp.sim import simulate_log
from trackstamp.tracking.persistency import DEFAULT_TRANSITION_MATRIX

OUT = Path(__file__).resolve().parents[1] / "src" / "trackstamp" / "data" / "default_profile.json"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--minutes", type=float, default=8.0)
    ap.add_argument("--logs", type=int, default=5)
    ap.add_argument("--out", type=Path, default=OUT, help="where to write the profile (default: the package's)")
    ap.add_argument("--keep", type=Path, default=None, help="folder to keep (and reuse) the simulated logs in")
    ap.add_argument("--from", dest="source", type=Path, default=None,
                    help="start from this stored profile instead of simulating the design logs")
    ap.add_argument("--restrict", default="",
                    help="comma-separated labelling subset to re-make the profile for (restrict_profile)")
    args = ap.parse_args()
    subset = tuple(n for n in args.restrict.split(",") if n)
    if args.source is not None:
        if not subset:
            ap.error("--from needs --restrict")
        prof = restrict_profile(DesignProfile.from_json(args.source), subset,
                                note=f"from {args.source.name} by tools/make_default_profile.py --restrict")
        prof.to_json(args.out)
        print(f"wrote {args.out}: subset {prof.feature_subset} (restricted from {prof.selection['restricted_from']})")
        return
    cfg = TrackstampConfig()
    sim_cfg = cfg.sim.model_copy(update={"camera_width_px": 640, "camera_height_px": 512})
    with tempfile.TemporaryDirectory() as tmp:
        logs = []
        for seed in range(args.logs):
            folder = Path(tmp) if args.keep is None else args.keep
            p = folder / f"design_{seed}_{args.minutes:g}min"
            if not (p / "groundtruth.parquet").is_file():
                simulate_log(p, scenario="design", duration_s=60.0 * args.minutes, seed=seed, config=sim_cfg)
            logs.append(p)
        prof = design_profile(logs, [p / "groundtruth.parquet" for p in logs], cfg, DEFAULT_TRANSITION_MATRIX,
                              provenance={"scenario": "design", "seeds": list(range(args.logs)),
                                          "minutes_per_log": args.minutes,
                                          "camera_px": [sim_cfg.camera_width_px, sim_cfg.camera_height_px],
                                          "command": (f"python tools/make_default_profile.py --minutes {args.minutes:g}"
                                                      f" --logs {args.logs}"),
                                          "bootstrap_transition_matrix": DEFAULT_TRANSITION_MATRIX.tolist(),
                                          "stamp_config": cfg.stamp.model_dump(),
                                          "clustering_config": cfg.clustering.model_dump()})
    prov_logs = [f"design seed {s} ({args.minutes:g} min, simulated by this tool)" for s in range(args.logs)]
    prof = prof.with_updates(provenance={**prof.provenance, "logs": prov_logs})
    if subset:
        prof = restrict_profile(prof, subset, note="tools/make_default_profile.py --restrict")
    prof.to_json(args.out)
    ts = prof.selection.get("transfer_scores", {})
    rec = ", ".join(f"{c} {ts[f'recall_{c}']:.3f}" for c in ("bike", "pedestrian", "car") if f"recall_{c}" in ts)
    print(f"wrote {args.out}: subset {prof.feature_subset} (rule {prof.selection.get('subset_rule')}; "
          f"leave-one-log-out recall {rec or 'n/a'}); per-class statistics of "
          f"{len(prof.design_class_stats.get('names', []))} features")


if __name__ == "__main__":
    main()
