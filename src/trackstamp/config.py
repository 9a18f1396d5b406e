"""One nested configuration tree: a small pydantic model per stage (KISS-ICP style).

Factories unpack a stage's model into the keyword arguments of its constructor, so the
algorithms never see pydantic. Every run writes the resolved tree (``config.yaml``).
Each stage's section is owned by that stage; add fields there, with units in their names.
"""

from __future__ import annotations

from pathlib import Path

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from trackstamp.errors import InputError


class _Section(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class TopicsConfig(_Section):
    """Contract 1 topic names."""

    scan: str = "/scan"
    pose: str = "/odom"
    tf: str = "/tf"
    tf_static: str = "/tf_static"
    image: str = "/camera/image/compressed"
    image_raw: str = "/camera/image"
    camera_info: str = "/camera/camera_info"
    odom_frame: str = "odom"
    base_frame: str = "base_link"
    camera_frame: str = "camera_optical"


class ReaderConfig(_Section):
    topics: TopicsConfig = TopicsConfig()
    decode_images: bool = True
    pose_max_gap_s: float = Field(0.5, gt=0, description="largest pose gap bridged by interpolation")


class SimConfig(_Section):
    """Simulator defaults; the scenario presets override some of them."""

    scenario: str = "campus"
    duration_s: float = Field(600.0, gt=0)
    seed: int = 0
    laser_mode: str = Field("0.5deg", pattern="^(0.5deg|1deg)$")
    camera: bool = True
    camera_width_px: int = 1280
    camera_height_px: int = 1024
    camera_rate_hz: float = 5.0
    jpeg_quality: int = Field(85, ge=10, le=100)
    camera_hfov_deg: float = Field(70.0, gt=10, lt=170)
    camera_k1: float = Field(0.0, description="radial distortion k1 of the rendered image (plumb_bob)")
    camera_k2: float = 0.0
    image_noise_sigma: float = Field(2.5, ge=0, description="sensor noise, grey levels (0-255)")
    degrade_from_s: float | None = Field(None, description="camera degrades from this log time on")
    degrade_kind: str = Field("noise", pattern="^(noise|dark)$")
    degrade_strength: float = Field(0.3, ge=0, description="noise: extra sigma on [0,1] channels (1 = unit "
                                                             "variance); dark: brightness loss 0..1")
    max_range_m: float = Field(80.0, gt=1)
    range_sigma_m: float = Field(0.015, ge=0)
    range_quantum_m: float = Field(0.01, ge=0)
    dropout_prob: float = Field(0.003, ge=0, le=1)
    mixed_pixel_prob: float = Field(0.5, ge=0, le=1)
    vegetation_jitter_m: float = Field(0.04, ge=0)
    laser_height_m: float = 0.7
    odom_scale_sigma: float = Field(0.005, ge=0, description="per-log odometry scale error")
    odom_yaw_bias_sigma_radps: float = Field(0.002, ge=0)
    odom_speed_noise_mps: float = Field(0.03, ge=0)
    odom_yaw_rate_noise_radps: float = Field(0.004, ge=0)
    groundtruth_radius_m: float = Field(80.0, gt=0)
    spawn_radius_m: float = Field(110.0, gt=20)
    render_workers: int = Field(2, ge=0, description="processes rendering camera frames (0: in-process)")


class MotionConfig(_Section):
    """Motion detection (Katz et al. 2008): free-space evidence from previous scans.

    Inverse sensor model: P(dynamic | an earlier beam passed through the spot) = p_hit,
    | it ended at the spot = p_static, | an earlier no-return went past it = p_no_return.
    """

    n_previous_scans: int = Field(3, ge=1)
    p_hit: float = Field(0.75, gt=0, lt=1)
    p_static: float = Field(0.4, gt=0, lt=1)
    p_no_return: float = Field(0.6, gt=0, lt=1)
    prior: float = Field(0.5, gt=0, lt=1)
    free_margin_m: float = Field(0.2, ge=0, description="an earlier beam counts as passing through a return's "
                                 "spot when it reached this much beyond it (beyond the range noise). Session 12 "
                                 "(helper WALK), with range_sigma_fraction 0.01 -> 0.003: 0.3 -> 0.2, see there")
    range_sigma_m: float = Field(0.03, gt=0)
    range_sigma_fraction: float = Field(0.003, ge=0, description="range noise model sigma(r) = range_sigma_m + this * "
                                        "r. Session 12 (helper WALK): 0.01 gave sigma 0.30 m at 27 m (0.42 m for a "
                                        "pair; the simulator's noise is 1.5 cm), so a far return got almost no "
                                        "evidence either way (P ~ prior 0.5: far walkers' tracks never Redetected, "
                                        "far clutter neither). 0.01 / 0.3 m -> 0.003 / 0.2 m, tracker replay on "
                                        "re-recorded input, tracker seeds 0-3: tuning (campus 12/77/31, crowded "
                                        "5/12) MOTA 0.709 -> 0.723 (every log up), IDF1 0.716 -> 0.723, misses "
                                        "2512 -> 2357, false positives 291 -> 300, moving tracks ending persistent "
                                        "0.814 -> 0.802, static clutter persistent 0.034 -> 0.027; validation (campus "
                                        "53/44, crowded 41) 0.765 -> 0.777 (0.703/0.839/0.752 -> 0.734/0.854/0.744), "
                                        "IDF1 0.725 -> 0.735, moving persistent 0.824 -> 0.829, clutter 0.025 -> "
                                        "0.026 (crowded 41 0.030 -> 0.049); datmo overtakes box RMS seeds 0-3 "
                                        "0.166/0.162/0.219/0.183 -> 0.180/0.185/0.100/0.163 m, coverage 57/49/59/52 -> "
                                        "59/57/63/61 %. 0.002 / 0.15 m: tuning 0.727, IDF1 0.719, moving persistent "
                                        "0.796 (crowded 5/12 0.662/0.696 against 0.670/0.705). With the 08:40 tree's "
                                        "tracker (centroid_noise on): tuning 0.715 -> 0.720, validation 0.763 -> "
                                        "0.779, moving persistent 0.802 -> 0.789 / 0.827 -> 0.820; "
                                        "perception/motion.py")
    scan_interval_s: float = Field(0.15, ge=0, description="target age step of the earlier scans compared")
    max_age_s: float = Field(1.0, gt=0)
    neighbour_beams: int = Field(1, ge=0)
    no_return_range_m: float = Field(30.0, gt=0, description="no-return reach when range_max is not finite")
    p_recede: float = Field(0.7, gt=0, lt=1, description="P(dynamic) from the receding test")
    max_object_speed_mps: float = Field(15.0, ge=0, description="receding test (objects moving away along the "
                                        "beams) on when > 0; the fastest object it allows (0: off)")
    recede_tolerance_m: float = Field(0.1, ge=0, description="receding test: the earlier scans' gaps must fit "
                                      "gap = v * lag within this plus recede_tolerance_fraction * gap")
    recede_tolerance_fraction: float = Field(0.05, ge=0)
    min_receding_scans: int = Field(2, ge=1, description="receding test: earlier scans that must support it")
    mixed_pixel_jump_m: float = Field(0.3, ge=0, description="a return this far beyond one neighbour and before the "
                                      "other is a mixed pixel: no motion evidence (0: off)")
    pool_k: int = Field(3, ge=0, description="chain pooling: when the k-th largest P(dynamic) of a chain of returns "
                        "(consecutive, closer than pool_gap_m) exceeds pool_min_p, all its returns get it (0: off)")
    pool_gap_m: float = Field(0.3, gt=0)
    pool_min_p: float = Field(0.7, gt=0, lt=1)
    long_lags_s: list[float] = Field(default_factory=list, description="extra earlier scans compared, by age "
                                     "(s, <= max_age_s), beyond the k * scan_interval_s ones: slow movers. Session 11 "
                                     "(after the withhold rule), tracker replay seeds 0-3, tuning MOTA 0.708 -> "
                                     "0.698 at [0.9], 0.699 at [0.6], static clutter persistent 0.040 -> 0.052 / "
                                     "0.057 (perception/motion.py docstring)")
    margin_per_rad_m: float = Field(0.5, ge=0, description="free margin added per radian the ego turned since "
                                    "the earlier scan (0: off). Session 5 set 1.5 against /odom error in turns, "
                                    "which was the simulator's ego slipping sideways (fixed in session 6: noiseless "
                                    "/odom now exact, per 0.27 s error in turns 10-17 -> 0.2-0.4 cm mean). On "
                                    "the fixed simulator (campus 12/77/31, crowded 5, 120 s) confirmed moving MOTA "
                                    "0 / 0.5 / 1.5: 0.704/0.681/0.703/0.617 (mean 0.676), 0.741/0.656/0.707/"
                                    "0.633 (0.684), 0.743/0.653/0.708/0.608 (0.678); static clutter ending "
                                    "persistent mean 0.037 / 0.037 / 0.030, moving 0.707 / 0.742 / 0.720: 0.5 by "
                                    "the mean, a gain within log-to-log noise; per return, scenery flagged 0.16 % "
                                    "at 0 and 1.5 alike. Real odometry (datmo overtakes, tracker seed 0), 0 / 0.5 / "
                                    "1.5: box RMS 0.230 / 0.135 / 0.248 m, coverage 64 / 70 / 67 %")
    max_parallax_rad: float = Field(0.0, ge=0, description="an earlier scan that saw a return's spot from a direction "
                                    "more than this off the current one gives it no evidence (0: off)")
    dynamic_threshold: float = Field(0.6, gt=0, lt=1, description="P(dynamic) above which a return is dynamic")
    segment_score_k: int = Field(3, ge=1, description="segment score = k-th largest P(dynamic) of its returns")
    segment_dynamic_threshold: float = Field(0.7, gt=0, lt=1, description="a segment is dynamic when its score exceeds it")
    occlusion_fallback_lags_s: list[float] = Field(default_factory=list, description="occlusion fallback: a return "
                                                   "that every regular earlier scan saw occluded (its beam ended "
                                                   "well before the spot), and with no neighbour beam nearer by more "
                                                   "than mixed_pixel_jump_m, gets the evidence of the youngest older "
                                                   "scan, by these ages (s, <= max_age_s), that saw the spot "
                                                   "(empty: off). Session 13 (helper OCCL), [0.6, 0.9], tracker "
                                                   "replay seeds 0-3 on re-recorded input: tuning MOTA 0.720 -> "
                                                   "0.724, IDF1 0.724 -> 0.725, false positives 281 -> 300 per log, "
                                                   "moving tracks ending persistent 0.789 -> 0.811; validation "
                                                   "0.779 -> 0.786, IDF1 0.731 -> 0.744, moving persistent 0.820 -> "
                                                   "0.818; static clutter persistent <= 3.8 %; detector 0.186 -> "
                                                   "0.242 ms per scan. Off: gains at the seeds' noise, crowded 12 and "
                                                   "campus 44 lose (perception/motion.py)")
    occlusion_bracket: bool = Field(False, description="occlusion fallback: a blind return is tried again on the "
                                    "regular scans (then the older ones) with the two beams either side of the spot "
                                    "instead of the 3-beam window. Session 13 (helper OCCL), with "
                                    "occlusion_fallback_lags_s [0.6, 0.9]: tuning MOTA 0.720 -> 0.726, validation "
                                    "0.779 -> 0.792, false positives 281 -> 319 / 254 -> 256 per log, moving "
                                    "persistent 0.789 -> 0.813 / 0.820 -> 0.806, static clutter persistent up to 4.4 % "
                                    "(campus 31); detector 0.186 -> 0.384 ms per scan. Off (perception/motion.py)")


class SegmentationConfig(_Section):
    """Single-linkage segmentation at 0.3 m (paper §4.1.2), and the range the front end uses."""

    distance_threshold_m: float = Field(0.3, gt=0)
    min_points: int = Field(1, ge=1)
    max_range_m: float = Field(
        45.0, gt=0,
        description="segments whose nearest return is farther from the laser are dropped (neither "
                    "tracked nor used to start tracks): beyond it a pedestrian gives 1-2 returns at "
                    "0.5 deg, too few to track or to stamp, and the evaluation stops at 30 m; it "
                    "leaves 15 m for a track to start before an object enters the evaluated range")


class EgomotionConfig(_Section):
    """Scan-to-local-map ICP odometry, used when the log has no pose."""

    n_reference_scans: int = Field(5, ge=1, description="keyframes in the local map")
    max_iterations: int = Field(60, ge=1)
    max_correspondence_m: float = Field(0.3, gt=0)
    coarse_correspondence_m: float = Field(1.0, gt=0)
    tolerance: float = Field(1e-5, gt=0)
    dynamic_threshold: float = Field(0.6, gt=0, lt=1, description="returns above it are left out")
    keyframe_distance_m: float = Field(0.5, gt=0)
    keyframe_angle_rad: float = Field(0.1, gt=0)
    min_inlier_fraction: float = Field(0.4, ge=0, le=1)
    min_inliers: int = Field(20, ge=3)
    max_rmse_m: float = Field(0.15, gt=0)
    voxel_m: float = Field(0.05, ge=0)
    max_prediction_s: float = Field(1.0, gt=0)
    gap_s: float = Field(0.25, gt=0, description="after a longer gap also try 'no motion' as the initial guess")
    huber_m: float = Field(0.1, gt=0, description="Huber threshold on the whitened residual")
    map_free_margin_m: float = Field(0.3, ge=0, description="map points a scan sees through by more than this "
                                     "are dropped, and its returns behind them left out (0: off)")
    range_sigma_m: float = Field(0.03, gt=0, description="range noise of that free-space test")
    range_sigma_fraction: float = Field(0.01, ge=0)
    neighbour_beams: int = Field(1, ge=0, description="beams each side whose minimum range that test uses")
    retry_all_returns: bool = Field(True, description="on failure, retry with the returns flagged dynamic too")


class TrackerConfig(_Section):
    """Sample-based JPDA (Frank et al. 2003); see trackstamp.tracking for exact meanings."""

    n_particles: int = Field(200, ge=10, description="particles a track. Fewer, measured (session 19, helper "
                             "SPEED6; tracker replays, tuning logs, MOTA / IDF1 / moving persistent / static "
                             "clutter; 200: 0.725 / 0.727 / 0.828 / 0.032 over seeds 0-7): 150 0.724 / 0.717 / "
                             "0.827 / 0.032 (seeds 0-7), 128 0.722 / 0.715 / 0.827 / 0.034 (seeds 0-7), 100 "
                             "0.710 / 0.697 / 0.810 / 0.034 (seeds 0-3). IDF1 falls by 0.010-0.012 already at "
                             "150 (campus12 0.626 -> 0.598), so 200 stays; "
                             "the tracker stage costs ~1.8 us a scan per particle on the bench's crowded log "
                             "(in process, load ~8)")
    centroid_noise: bool = Field(True, description="each track is associated with its own sigma (tracking/"
                                 "centroid_noise.py): clip(max(centroid_noise_gain x the RMS residual of a line "
                                 "fit to its centroids of the last centroid_noise_window_s, centroid_noise_extent_"
                                 "gain x its extent), centroid_noise_floor_m, measurement_sigma_m). Why: a small "
                                 "car seen up close (datmo) gives centroids within 0.02 m step to step; with 0.25 "
                                 "m its velocity error is 1.1 m/s RMS and static fragments 0.5 m off take half "
                                 "the association weight. Session 12 (helper DATMO), datmo overtakes over "
                                 "tracker seeds 0-15: red car's box RMS 0.173 +- 0.040 -> 0.110 +- 0.040 m "
                                 "(seed 0 0.180 -> 0.070), coverage 59 -> 68 %, other bags unchanged. Tracker "
                                 "replay, seeds 0-3: MOTA tuning (campus 12/77/31, crowded 5/12) 0.709 -> 0.715, "
                                 "validation (campus 53/44, crowded 41) 0.765 -> 0.763, IDF1 0.716 -> 0.723 / "
                                 "0.725 -> 0.726, moving tracks ending persistent 0.814 -> 0.802 / 0.824 -> "
                                 "0.827, static clutter persistent 0.034 -> 0.031 / 0.025 -> 0.026; tracker "
                                 "CPU +~20 % (campus44 0.35 -> 0.42 ms per scan). Without the speed floor: "
                                 "datmo 0.101, tuning 0.707, validation 0.771, static 0.040 / 0.028 (a bush's "
                                 "track persistent in test_tracker); global measurement_sigma_m 0.15 / 0.1 "
                                 "instead: datmo 0.122 / 0.089 but tuning 0.708 / 0.686, moving persistent "
                                 "0.759 / 0.738 (cars and bikes lose their tracks); gain 5: datmo 0.116; floor "
                                 "0.15: 0.119; extent gain 0.35: 0.126; a 10 % mixture with the 0.25 m "
                                 "likelihood: datmo 0.123, tuning 0.704")
    centroid_noise_window_s: float = Field(0.6, gt=0, description="... time span of that line fit")
    centroid_noise_min_samples: int = Field(5, ge=3, description="... fewer centroids in it: measurement_sigma_m")
    centroid_noise_gain: float = Field(3.0, gt=0, description="... sigma per metre of residual")
    centroid_noise_floor_m: float = Field(0.1, gt=0, description="... the tightest sigma")
    centroid_noise_extent_gain: float = Field(0.25, ge=0, description="... sigma at least this x the track's "
                                              "extent (a bike's centroid jumps when its visible part changes)")
    centroid_noise_min_speed_mps: float = Field(0.3, ge=0, description="... only for tracks whose line moves "
                                                "at least this fast (clutter flickering in place keeps "
                                                "measurement_sigma_m: else its track follows the flicker)")
    # association (tracking/association.py)
    gate_m: float = Field(1.5, gt=0, description="gate radius around a track's mean position")
    gate_spread_factor: float = Field(2.0, ge=0, description="gate grows by this times the particle RMS spread")
    p_detection: float = Field(0.9, gt=0, lt=1)
    clutter_density_per_m2: float = Field(0.01, gt=0)
    measurement_sigma_m: float = Field(0.25, gt=0, description="segment-centroid noise")
    max_events: int = Field(20000, ge=1, description="joint events per cluster before the cheap-JPDA fallback")
    ess_fraction: float = Field(0.5, gt=0, le=1, description="resample when ESS < this * n_particles")
    # motion model (tracking/motion_model.py)
    accel_sigma_mps2: float = Field(2.0, ge=0, description="speed random walk, m/s per sqrt(s)")
    turn_accel_sigma_radps2: float = Field(1.0, ge=0, description="turn-rate random walk, rad/s per sqrt(s)")
    position_sigma_mps: float = Field(0.1, ge=0, description="position jitter, m per sqrt(s)")
    max_speed_mps: float = Field(20.0, gt=0)
    max_turn_rate_radps: float = Field(2.0, gt=0)
    fast_predict: bool = Field(True, description="the prediction draws its normals inline (SplitMix64 + 128-layer "
                               "ziggurat, motion_model.predict_fast) instead of numpy's generator and carries each "
                               "heading's cosine and sine: the same model, another random stream. Tracker replay, "
                               "seeds 0-3, off -> on: MOTA tuning logs 0.708 -> 0.707, validation 0.774 -> 0.764 "
                               "(campus53 seeds 4-11: 0.715 -> 0.717), IDF1 0.713 -> 0.716 / 0.738 -> 0.726, "
                               "moving persistent 0.780 -> 0.795 / 0.825 -> 0.818; tracker 0.62 -> 0.49 ms per "
                               "scan (busy machine); datmo overtakes RMS seeds 0-15 0.170 -> 0.184 m (seed 0 "
                               "0.135 -> 0.166), seed sd ~0.035 (session 11)")
    # initiation
    init_p_dynamic: float = Field(0.6, ge=0, le=1, description="segment mean P(dynamic) to start a track")
    init_min_points: int = Field(2, ge=1, description="returns of a candidate and its close neighbours. Session "
                                 "20 (helper TRK10), tuning replays seeds 0-1 (HEAD MOTA 0.729, false positives 335, "
                                 "moving persistent 0.840): 1: 0.702, 693, 0.740; 3: 0.660, 182, 0.867")
    init_exclusion_m: float = Field(0.8, ge=0, description="no new track this close to a track or another new one")
    init_explained_beta: float = Field(0.1, ge=0, le=1, description="a segment with sum_t beta_tj above this is "
                                       "explained (0.3 with centre_inherit: see there)")
    init_centre_exclusion_m: float = Field(0.0, ge=0, description="a small track updated this scan excludes new "
                                           "tracks only from segments whose centroid lies this close to its mean, "
                                           "and a segment that updated a track starts none (0: off, the return "
                                           "rule init_exclusion_m + extent for every track). 0.4 with "
                                           "init_explained_beta 0.5: second walkers of a group get tracks, mean "
                                           "MOTA +0.012 over init_rule_dynamic alone but crowded5 -0.01 (duplicate "
                                           "tracks on one walker) and moving tracks ending persistent 0.77 -> 0.69 (an earlier tracker). "
                                           "Session 17 with centre_inherit: see there")
    init_centre_max_extent_m: float = Field(0.4, ge=0, description="... small: extent at most this (pedestrians)")
    init_centre_max_cos: float = Field(1.0, ge=0, le=1, description="... and a small track moving at "
                                       "init_centre_dir_min_speed_mps or faster relaxes the return rule only for "
                                       "candidates abreast of it: |cos| of the angle between the offset from its mean "
                                       "and its velocity at most this (1: anywhere). Why: a bike seen end-on is a "
                                       "small track too, and its fragments lie along its way (session 17's "
                                       "re-streamed 3401/3402 with centre_inherit: 10 stamped tracks on one such "
                                       "bike, 8 of them labelled pedestrian or car; base 4, 2). 0.7 measured with "
                                       "centre_inherit and centre_heir_walkers: see centre_heir_min_age_s")
    init_centre_dir_min_speed_mps: float = Field(0.5, ge=0, description="... of a track at least this fast")
    centre_inherit: bool = Field(False, description="a track the centre rule starts within pair_parent_m of a small "
                                 "track updated this scan (a second walker abreast) is an heir of it, as a cut "
                                 "run's track (pair_inherit_persistency's rule, pair_grace_s): it takes the "
                                 "walker's P maximum once it has pair_inherit_min_redetected Redetected of its own "
                                 "and still walks beside it (False: it earns its verdict alone). Why: 46 % of the tuning "
                                 "replays' confirmed moving misses were a walker of a pair whose companion's track "
                                 "reported for both (tests/tracking/trkq7_budget.py, hyp_taken; its own measurement "
                                 "in ~60 % of them). Session 17, tracker replay seeds 0-3, tuning logs (campus "
                                 "12/77/31, crowded 5/12), MOTA / IDF1 / moving persistent / static persistent: "
                                 "base (centre rule off, explained 0.1) 0.720 / 0.724 / 0.789 / 0.029; centre 0.4 "
                                 "alone 0.734 / 0.721 / 0.787 / 0.025; + explained 0.3 0.741 / 0.729 / 0.734 / "
                                 "0.024; + explained 0.5 0.741 / 0.724 / 0.710 / 0.025; centre 0.4 + this 0.740 / "
                                 "0.724 / 0.805 / 0.029; + explained 0.3 (shipped) 0.749 / 0.721 / 0.798 / 0.026, "
                                 "false positives per log 281 -> 383, switches 29 -> 52, tracker CPU 0.29 -> 0.38 "
                                 "ms per scan; + explained 0.5 0.749 / 0.718 / 0.791 / 0.026; explained 0.3 with "
                                 "init_centre_max_extent_m 0.5 0.750 / 0.729 / 0.775 / 0.024; without pair_grace_s for the "
                                 "heirs 0.744 / 0.731 / 0.734 / 0.025 (most heirs deleted as duplicates before they "
                                 "settle); heirs settling only >= 0.3 m from their walker 0.748 / 0.721 / 0.798. "
                                 "Validation (campus 53/44, crowded 41), once: MOTA 0.779 -> 0.787 (campus 53 0.728 "
                                 "-> 0.757, 44 0.860 -> 0.837, crowded 41 0.749 -> 0.769), IDF1 0.731 -> 0.725, "
                                 "moving persistent 0.820 -> 0.796, static 0.027 -> 0.026, false positives per log "
                                 "~254 -> 484. Downstream (campus 3401/3402 re-streamed, fast CV, base -> on): "
                                 "persistent "
                                 "stamped tracks 581 -> 691 (pedestrian 272 -> 356), labels 98.64 +- 0.29 -> 96.57 +- "
                                 "0.36, combined 97.90 +- 0.95 -> 97.18 +- 1.16, laser SVM UL 94.62 -> 92.53: off "
                                 "(with init_centre_exclusion_m 0.4, init_explained_beta 0.3) until the labeller "
                                 "handles the extra walker tracks, as pair_span_m. Centre rule 0.4 alone: 617 tracks, labels 96.69 "
                                 "+- 0.26, combined 97.67. But HEAD with only tracker.random_state 1 reads labels 97.05 "
                                 "+- 0.20 (583 tracks): one tracker seed moves this pair's labels by 1.6, so the "
                                 "downstream effect needs several tracker seeds to tell. Session 18: the heirs' "
                                 "rules init_centre_max_cos, centre_heir_walkers, centre_heir_min_age_s (see there)")
    centre_heir_min_age_s: float = Field(0.0, ge=0, description="centre_inherit's heir takes its parent's P "
                                         "maximum at its first update from this age on (0: persistency.min_age_s). "
                                         "Session 18 (helper TRKQ8), all with centre_inherit, centre 0.4, explained "
                                         "0.3; tracker replay seeds 0-3, tuning logs, MOTA / IDF1 / moving persistent "
                                         "/ static persistent, false positives and switches per log: HEAD (all off) "
                                         "0.728 / 0.723 / 0.816 / 0.029; centre_inherit alone 0.746 / 0.718 / 0.802 / "
                                         "0.027, fp 410, sw 52; + init_centre_max_cos 0.7 + centre_heir_walkers "
                                         "0.748 / 0.730 / 0.808 / 0.028, fp 358, sw 50; + this 1.5 s 0.746 / 0.728 / "
                                         "0.802 / 0.027, fp 363, sw 54 (validation once: 0.794 / 0.733 / 0.785 / "
                                         "0.024 against HEAD 0.779 / 0.737 / 0.824 / 0.032). The extra false "
                                         "positives of centre_inherit alone are second tracks on a matched walker "
                                         "(trkq7_budget, seed 0: campus 77 dup 161 -> 304, crowded 5 232 -> 300; "
                                         "both rules: 148 / 242), its extra switches hand-overs while the old "
                                         "track lives (crowded 5 overlap 45 -> 62, swapped back 21 -> 37). "
                                         "Downstream (3401/3402 streamed laser-only, EM labels of every stamped "
                                         "track against the truth; HEAD's equals the full set's), tracker seeds 0 / "
                                         "1: HEAD 98.05 / 97.67 (577 / 574 stamped); centre_inherit alone 96.10 / "
                                         "96.15 (683 / 662; inherited heirs stamped 70 / 72, 5 / 5 wrong); both "
                                         "rules 97.10 / 97.82 (635 / 661; heirs 50 / 67, 2 / 0 wrong); + this 1.5 s "
                                         "97.08 / 97.81 (632 / 657; heirs 31 / 37, 0 / 0 wrong). The heirs are "
                                         "clean now; what is left of the gap (seed 0) is mostly impure tracks (gt "
                                         "purity < 0.65) that HEAD's stream has too, elsewhere (the random stream "
                                         "differs from the first extra track on), and the fragments of one bike. So "
                                         "all stay off: moving persistent is lower (more, shorter walker tracks) "
                                         "and seed 0's labels fall ~1 point. Full re-streams + fast CV (with "
                                         "camera), HEAD -> all three rules (this 1.5 s), labels / combined UL: seed "
                                         "0 98.01 +- 0.45 -> 97.12 +- 0.47 / 98.44 +- 1.33 -> 98.26 +- 1.24, seed 1 "
                                         "97.67 +- 0.26 -> 97.73 +- 0.44 / 98.36 +- 0.90 -> 98.24 +- 0.89. Tried: an "
                                         "heir reporting nothing until settled (moving persistent back to 0.815, MOTA "
                                         "0.748 -> 0.734; with 1.5 s 0.726; labels seed 0 96.60 / 96.82)")
    centre_heir_walkers: bool = Field(False, description="centre_inherit's heir inherits only when neither it nor "
                                      "its parent was ever faster than peel_max_speed_mps (two walkers; not a "
"bike's fragment, not an heir that jumped onto another object); measured with "
                                      "init_centre_max_cos: see centre_heir_min_age_s")
    travel_min_m: float = Field(1.5, ge=0, description="> 0: a track whose updating centroids never lay this far "
                                "from its first one, though it was updated over at least travel_min_age_s, is "
                                "not persistent whatever its P (Tracker._summary; 0: off). Why: the persistent "
                                "tracks on scenery (a bush's or a far wall's hops the chains' line speed takes "
                                "for a far walker) jitter in place for seconds (seed 0, tuning logs: those in "
                                "view moved 0.2-1.5 m from their start over 2.1-4.6 s, net 0.06-0.5 m/s), a "
                                "walker or car leaves. Session 20 (helper FP10), tracker replay, tuning logs "
                                "(campus 12/77/31, crowded 5/12), seeds 0-3 / 4-7, off -> 1.5 m over 2 s: MOTA "
                                "0.725 -> 0.732 / 0.725 -> 0.731, IDF1 0.729 -> 0.732 / 0.725 -> 0.728, false "
                                "positives a log 350 -> 288 / 352 -> 300 (misses 2297 -> 2302 / 2299 -> 2301), "
                                "static clutter persistent 0.031 -> 0.021 / 0.034 -> 0.024, moving persistent "
                                "0.827 -> 0.825 / 0.830 -> 0.829 (the flipped 'moving' tracks sat on a static "
                                "spot a walker passed within 1 m). What-if on the same replays (verdicts "
                                "flipped after the run, seeds 0-3): 1.0 m 0.731, 1.25 m 0.732, 2.0 m 0.728 "
                                "(moving persistent 0.827 -> 0.816: slow walkers, far-side cars); age 1.5 s "
                                "as 2 s, 3 s 0.727 (the clutter tracks are short). Validation (campus 53/44, "
                                "crowded 41, seeds 0-3, once): MOTA 0.782 -> 0.783, IDF1 0.735 -> 0.736, false "
                                "positives 303 -> 285, clutter 0.028 -> 0.022, moving persistent 0.848 -> 0.842 "
                                "(crowded 41 0.803 -> 0.786: slow walkers and a bike starting, under 0.75 m/s "
                                "over their first 2 s). Downstream (tuning pairs re-streamed, fast CV): "
                                "3201/3202 labels 97.63 -> 97.79, SVM TL 97.63 -> 97.58, LogitBoost TL 97.85 -> "
                                "97.70, combined 98.89 -> 98.88, Table 7 98.64 -> 98.71; 3401/3402 96.42 -> "
                                "96.19, 96.49 -> 96.51, 97.01 -> 96.74, 98.17 -> 98.13, 97.88 -> 97.85 (all "
                                "within a fold sd; persistent tracks 683 -> 661 / 614 -> 595, of the 19 lost on "
                                "3401/3402 10 unlabelled clutter, 8 cars creeping). The test's cost: one hypot "
                                "per updated track a scan")
    travel_min_age_s: float = Field(2.0, ge=0, description="... the updates' span a track needs for that test")
    init_rule_dynamic: bool = Field(True, description="segments dynamic by the Redetected rule (mean or k-th "
                                    "largest P(dynamic), see redetect_kth) also start tracks, not only those of "
                                    "mean P >= init_p_dynamic: a slow car's or a car's along-itself returns drag "
                                    "its mean P below 0.6. Tracker replay, 5 held-out logs, 2 seeds, mean "
                                    "confirmed moving MOTA: 0.637 -> 0.655 before the detector's chain pooling "
                                    "(motion.pool_k), 0.655 -> 0.659 with it (pooling lifts such chains itself; "
                                    "eval_frontend, same tree: 0.656 -> 0.659, IDF1 0.670 -> 0.675)")
    init_position_sigma_m: float = Field(0.1, ge=0)
    init_speed_slow_mps: float = Field(2.5, gt=0, description="half the particles: speed uniform in a disc of this radius")
    init_speed_max_mps: float = Field(12.0, gt=0, description="the other half: disc of this radius")
    # observations, HMM input and deletion (tracking/tracker.py)
    group_m: float = Field(0.8, ge=0, description="neighbouring segments closer than this form one measurement (0: "
                           "off; 0.5 splits pedestrians walking 0.55 m apart, +0.003 mean MOTA on simulated logs, "
                           "but on the datmo bags the small car's track covered 17 instead of 48 % of its scans)")
    group_lag: int = Field(1, ge=1, description="grouping also joins segments up to this many places apart in beam "
                           "order (a background return between a pedestrian's legs; 1: consecutive only)")
    group_lag_m: float = Field(0.8, gt=0, description="... when their end returns are closer than this")
    split_margin_m: float = Field(0.0, ge=0, description="a measurement with returns this close to the predicted "
                                  "means of two or more tracks is split among them by nearest track (0: off)")
    split_min_scans: int = Field(5, ge=1, description="tracks updated at least this often take part in the split")
    assoc_min_beta: float = Field(0.3, ge=0, le=1, description="best beta_tj needed to count a track as updated")
    redetect_p_dynamic: float = Field(0.6, ge=0, le=1, description="segment mean P(dynamic) for Y = Redetected")
    redetect_kth: int = Field(3, ge=1, description="a segment is also dynamic when its k-th largest P(dynamic) ...")
    redetect_kth_p_dynamic: float = Field(0.7, gt=0, le=1, description="... reaches this (1: off); a car's long "
                                          "sides moving along themselves drag its mean P down")
    redetect_min_speed_mps: float = Field(0.3, ge=0, description="Y = Redetected also needs the track's estimated "
                                          "speed at least this (a track that does not move is no moving object)")
    redetect_displacement_m: float = Field(0.0, ge=0, description="Y = Redetected also when the updating segment's "
                                           "centroid lies this far from the track's centroid redetect_window_s "
                                           "earlier (0: off). Session 6, tracker replay, 6 held-out logs x 2 "
                                           "seeds, 0.5 with redetect_vacated_m 0.3, redetect_max_radius_m 1: "
                                           "misses -13 % but false positives x2.5, static tracks persistent "
                                           "0.043 -> 0.141, mean MOTA 0.698 -> 0.631 (logs with the simulator's "
                                           "odometry bug in turns). Session 7, fixed simulator, tracker replay, "
                                           "campus 12/77/31 + crowded 5/12 x 2 seeds, same settings: mean MOTA "
                                           "0.679 -> 0.644, misses -13 %, false positives 359 -> 1001, static "
                                           "tracks persistent 0.037 -> 0.096; with delete_min_age_s 4: 0.623. "
                                           "Displacement from the track's first centroid instead (1.5 m, that "
                                           "place seen empty, >= 3 returns): 0.689 -> 0.634, false positives "
                                           "413 -> 923 (tracks sliding onto parked cars, over vegetation); removed")
    redetect_window_s: float = Field(1.0, gt=0, description="time span of that displacement")
    redetect_vacated_m: float = Field(0.0, ge=0, description="... and only when no return of the scan lies within "
                                      "this of the earlier centroid nor in front of it (0: not checked)")
    redetect_max_radius_m: float = Field(1e9, gt=0, description="... counted only for segments of at most this "
                                         "radius (a wall's visible part slides as the ego moves)")
    max_missed_s: float = Field(1.0, gt=0)
    delete_p_persistent: float = Field(0.05, ge=0, le=1)
    delete_min_age_s: float = Field(8.0, ge=0, description="a never-persistent track is deleted for low P only "
                                    "once this old, s since its first step (0: persistency.min_age_s, the "
                                    "verdict's), when it moves (static_speed_mps) and is at most "
                                    "delete_min_age_max_extent_m in extent; others at delete_min_age_static_s. "
                                    "Why: a re-acquired walker flagged in a third of the scans needs seconds "
                                    "before a run of Redetected lifts it, and a track that ends persistent "
                                    "counts all its scans. Session 7, tracker replay (campus 12/77/31 + crowded "
                                    "5/12 tuning / campus 53/44 + crowded 41 validation, tracker seeds 0/1), "
                                    "1.56 -> 8 with the two below: mean confirmed moving MOTA 0.679 -> 0.690 / "
                                    "0.756 -> 0.762, IDF1 0.697 -> 0.694 / 0.732 -> 0.725, moving tracks ending "
                                    "persistent 0.728 -> 0.768 / 0.760 -> 0.784, static clutter 0.037 -> 0.034 "
                                    "/ 0.022 -> 0.020. Without the extent cap tuning MOTA 0.697 (4 s: 0.689, 30 "
                                    "s: 0.689) but datmo overtakes' coverage 70 -> 43 % (a car's kept "
                                    "never-persistent track, buried at P ~ 0.003, keeps a fresh track from "
                                    "starting on the car)")
    delete_min_age_static_s: float = Field(1.56, ge=0, description="... for the other tracks: slower than "
                                           "static_speed_mps (clutter) or larger (0: delete_min_age_s). 1.56 = 58.5 "
                                           "laser periods at 37.5 Hz: the 60th HMM step, session 3's tuned value; a "
                                           "duration, so the same on the 12.8 Hz datmo bags (the 21st step there)")
    delete_min_age_max_extent_m: float = Field(1.0, gt=0, description="... delete_min_age_s only for tracks of "
                                               "at most this extent (radius of their recent segments: walkers, "
                                               "bikes, a car's end). Cap 0.7 / 1.0 / 1.2, same runs: tuning MOTA "
                                               "0.684 / 0.690 / 0.702, validation 0.758 / 0.762 / 0.765; datmo "
                                               "overtakes at tracker seed 0 within 1 m 96 / 91 / 84.8 % (bound 85: "
                                               "1.2 fails the test), RMS 0.247 / 0.218 / 0.204 m (bound 0.30); "
                                               "1.0 over seeds 0-3: RMS 0.218/0.260/0.140/0.207 (1.56 s: "
                                               "0.135/0.194/0.213/0.162), coverage 76/55/64/67 % "
                                               "(70/68/65/55); other bags within their bounds")
    max_unpersistent_s: float = Field(1.0, ge=0, description="an established track is deleted after this long below delete_p_persistent")
    static_speed_mps: float = Field(0.5, ge=0, description="established tracks at least this fast get max_unpersistent_moving_s (0: off)")
    max_unpersistent_moving_s: float = Field(5.0, ge=0)
    duplicate_m: float = Field(0.5, ge=0, description="of two tracks this close with similar velocity, the younger is deleted")
    duplicate_abreast_m: float = Field(0.0, ge=0, description="... but not two whose means lie this far apart "
                                       "(up to duplicate_m) abreast of their mean velocity (two walkers of a group; 0: "
                                       "off). Why: with the walkers' switches a group's second walker gets a track, "
                                       "which rule (d) deleted once pair_grace_s ran out (two walkers 0.55 m abreast, "
                                       "their means jittering within 0.5 m) and the initiator started again: "
                                       "fragments of ~30 scans (tests/tracking/test_group12_abreast.py). Session 22 "
                                       "(helper GROUP12), tracker replay, tuning logs, seeds 0-3 / 4-7, the switches "
                                       "(pair_span_m 0.55, init_centre_exclusion_m 0.4, init_explained_beta 0.3, "
                                       "centre_inherit, centre_inherit_with_pairs, centre_heir_walkers, "
                                       "init_centre_max_cos 0.7) without -> with 0.3: MOTA 0.757 -> 0.764 / 0.761 -> "
                                       "0.763 (paired per seed +0.011 +0.010 -0.000 +0.003 / -0.005 +0.008 +0.009 "
                                       "-0.002), IDF1 0.732 -> 0.742 / 0.733 -> 0.733, false positives a log 368 -> "
                                       "376 / 387 -> 376, switches 51 -> 51 / 58 -> 55, moving persistent 0.811 -> "
                                       "0.810 / 0.802 -> 0.805, clutter 0.021 -> 0.019 / 0.021 -> 0.019 (0.25: 0.764, "
                                       "0.743, 369, 0.809, 0.018 at seeds 0-3); with pair_span_m 0.55 alone 0.748 -> 0.751 / 0.747 -> 0.750, IDF1 "
                                       "0.731 -> 0.740 / 0.734 -> 0.738, moving persistent 0.822 -> 0.818 / 0.825 -> "
                                       "0.821; both within about the seed spread (per-seed sd of the paired "
                                       "difference 0.005-0.010); validation once (campus 53/44, crowded "
                                       "41, seeds 0-3): 0.785 -> 0.793 (every log up), IDF1 0.726 -> 0.731, moving "
                                       "persistent 0.795 -> 0.810, clutter 0.034 -> 0.030. HEAD's defaults with 0.3: "
                                       "MOTA 0.732 -> 0.732, false positives 288 -> 279, moving persistent 0.825 -> "
                                       "0.830 (no second walker's track to keep). Off: it serves the switches, which "
                                       "stay off (HEAD: MOTA 0.732 / 0.731, moving persistent 0.825 / 0.829)")
    duplicate_abreast_max_cos: float = Field(0.7, ge=0, le=1, description="... abreast: |cos| of the angle between "
                                             "their offset and their mean velocity at most this")
    duplicate_abreast_min_speed_mps: float = Field(0.5, ge=0, description="... their mean velocity at least this fast")
    duplicate_speed_mps: float = Field(1.0, ge=0)
    shadow_m: float = Field(0.0, ge=0, description="a never-persistent track this close to an older once-persistent "
                            "track is deleted, whatever its velocity (0: off)")
    peel_m: float = Field(0.0, ge=0, description="returns of a measurement farther than this from the nearest "
                          "pedestrian-sized track that claims it (a return within this of its mean) are peeled "
                          "off as a measurement of their own, which may start a track: a second walker abreast "
                          "(0: off; see tracker.peel_claimed). Tracks updated split_min_scans times take part. "
                          "Tracker replay, 7 held-out logs x 3 seeds, with peel_max_extent_m 0.45, split_min_scans "
                          "15, duplicate_m 0.35: mean confirmed moving MOTA 0.662 -> 0.671, IDF1 0.693 -> 0.699, "
                          "misses -9 %, false positives +21 %, switches 24 -> 34, 2 of 7 logs worse, tracker CPU "
                          "+~20 %; datmo box RMS not worse (overtakes 0.24 -> 0.18) but parallel's coverage "
                          "77 -> 59 %; peel_max_extent_m 0.6: mean 0.670 / 0.695. eval_frontend crowded5 on "
                          "the 06:30 tree: 0.547 / 0.607 -> 0.593 / 0.650, stream 3.78 -> 4.19 ms/scan. Not a "
                          "default: within ~2 sigma of the seed noise and worse on campus77, crowded41 and datmo")
    peel_max_extent_m: float = Field(0.7, gt=0, description="... pedestrian-sized: extent at most this")
    peel_max_speed_mps: float = Field(2.5, gt=0, description="... and estimated speed at most this")
    peel_min_points: int = Field(2, ge=1, description="... a remainder of fewer returns stays with its track")
    revive_s: float = Field(0.0, ge=0, description="an established (once persistent) track missed for max_missed_s "
                            "is lost, not ended, for this long more: it takes part in no association, and a new "
                            "track's segment within its revival gate revives it instead (same id, verdict, "
                            "velocity particles): a walker back from behind an occluder (0: off). Tracker "
                            "replay, 6 held-out logs (campus 12/77/31/44, crowded 12/5) x 2 seeds, revive_s 3: "
                            "mean confirmed moving MOTA 0.698 -> 0.703, IDF1 0.669 -> 0.672, moving tracks "
                            "persistent 0.774 -> 0.765, static 0.043 -> 0.044; 3 logs better (crowded12 +0.033, "
                            "campus12 +0.016), 3 worse (campus31, crowded5 -0.010); validation (campus53, "
                            "crowded41, 2 seeds) 0.739 -> 0.750, IDF1 0.754 -> 0.759, static persistent 0.027 "
                            "-> 0.038. Within ~2 sigma of the seed noise: not a default. Session 7 (5 tuning "
                            "logs / campus 53/44 + crowded 41, 2 seeds): 0.679 -> 0.675 / 0.756 -> 0.748; on "
                            "top of delete_min_age_s 4 (every size) 0.689 -> 0.692, 30 s 0.689 -> 0.695, 8 s "
                            "with extent cap 0.7 0.684 -> 0.686 (validation 0.758 -> 0.759): still noise")
    revive_gate_m: float = Field(1.0, gt=0, description="... revival gate radius around the lost track's predicted mean")
    revive_gate_mps: float = Field(0.5, ge=0, description="... which grows by this per second since the last update")
    chain_redetect_all: bool = Field(True, description="every track keeps a chain of the measurements that update "
                                     "it, and Y = Redetected also when the chain moves (tracker.MotionChains: over "
                                     "chain_window_s displaced >= chain_min_displacement_m along a line, every "
                                     "sample within chain_line_tol_m of it, linked >= chain_min_fill of the scans, "
                                     "old place seen empty) and the measurement's mean P(dynamic) is at least "
                                     "chain_min_p_dynamic: a walker flagged in a third of the scans (heading away "
                                     "from the laser) moves steadily, clutter does not. Unlike the removed "
                                     "redetect_displacement_m (one displacement, MOTA 0.679 -> 0.644) the whole "
                                     "path must be a line and the segment small. Session 8, tracker replay, seeds "
                                     "0/1, tuning campus 12/77/31 + crowded 5/12 / validation campus 53/44 + crowded "
                                     "41, with the four settings below: mean confirmed moving MOTA 0.690 -> 0.704 / "
                                     "0.762 -> 0.773 (validation: every log up, 0.725/0.825/0.737 -> "
                                     "0.729/0.839/0.749), IDF1 0.694 -> 0.712 / 0.725 -> 0.739, misses -7 % / -10 "
                                     "%, false positives +17 % / +27 %, moving tracks ending persistent 0.768 -> "
                                     "0.787 / 0.784 -> 0.836, static clutter persistent 0.034 -> 0.039 / 0.020 -> "
                                     "0.037 (campus44 0.055). Tuning variants: default thresholds (0.5 m, 0.15 m, "
                                     "any size, no P floor) 0.697; P floor 0.3 0.697; + 0.4 m, 0.25 m (any size) "
                                     "0.700, static 0.045; + the ends test (chain_max_radius_m) at 0.15 m 0.700, static 0.046; "
                                     "shipped but chain_min_p_dynamic 0.2 0.702, static 0.042; chain_window_s 1.5 "
                                     "with 0.5 m 0.695. Tracker CPU "
                                     "(replay, campus31 alone): 0.83 -> 0.99 ms per scan (a chain update per "
                                     "track). Removed: starting tracks from unexplained measurements whose "
                                     "chain moves (particles' velocity from the chain; campus12 + crowded12, seed "
                                     "0, on this: MOTA 0.702 -> 0.659 / 0.694 with a P(dynamic) floor 0.3 / 0.15, "
                                     "misses -11 % but false positives x1.8, the chain-born persistent tracks all "
                                     "on sliding scenery), and the chain Redetected of those tracks alone")
    chain_min_p_dynamic: float = Field(0.3, ge=0, le=1, description="a chain's measurement needs at least this "
                                       "mean P(dynamic) to give Redetected (scenery: ~0)")
    chain_window_s: float = Field(0.75, gt=0, description="time span of a chain's motion test: 0.75 s, just under "
                                  "persistency.min_age_s, so a chain's evidence is there when the verdict's window "
                                  "opens (with 1.0 s the far walkers' tracks that the motion detector rarely flags, "
                                  "median 1.6 s long, had none until 1 s old and were often deleted by rule (b) at "
                                  "1.56 s before it lifted them). Session 17 (helper PERS), tracker replay seeds 0-3, "
                                  "1.0 -> 0.75: tuning (campus 12/77/31, crowded 5/12) moving tracks ending "
                                  "persistent 0.789 -> 0.816, static clutter 0.029 -> 0.029, MOTA 0.720 -> 0.728, "
                                  "IDF1 0.724 -> 0.723; validation (campus 53/44, crowded 41) 0.820 -> 0.824 (noise), "
                                  "clutter 0.027 -> 0.032 (crowded 41 0.040), MOTA 0.779 -> 0.779, IDF1 0.731 -> "
                                  "0.737; tuning seeds 0-7: 0.798 -> 0.812 (every log up), clutter 0.028 -> 0.027, MOTA 0.722 -> "
                                  "0.729 (crowded 12 0.715 -> 0.700); re-streamed 3201/3202, fast CV: labels 97.27 "
                                  "-> 97.57, combined 98.69 -> 98.69, laser SVM UL / TL 97.05 / 97.17 -> 96.89 / "
                                  "96.88 (within one fold sd). Tuning 0.6 s (displacement 0.3 m): 0.816, clutter 0.031, MOTA 0.723; 0.5 s "
                                  "(0.3 m): 0.806; 0.9 s: 0.806, clutter 0.032, MOTA 0.721; 0.75 s with "
                                  "displacement 0.35 m or fill 0.5 or vacated 0.25 m: the same figures")
    chain_speed_min_span_s: float = Field(0.4, ge=0, description="> 0: Y's speed part (redetect_min_speed_mps), "
                                          "the chains' test and the deleter's rules (b)/(c) read the larger of "
                                          "the particles' speed and the speed of a least-squares line through "
                                          "the track's chain (its measured centroids over ~chain_window_s, "
                                          "MotionChains.line_speed), once the chain's samples span at least "
                                          "this (0: the particles' speed). Why: a far walker's particle speed "
                                          "dips under static_speed_mps for a scan or two (median 1.0-1.4 m/s, "
                                          "at deletion 0.1-0.5) and rule (b) ends it at min_age_static_s at "
                                          "once; under redetect_min_speed_mps its dynamic segments are "
                                          "NonRedetected. Session 18 (helper PERS8), tracker replay, tuning "
                                          "logs (campus 12/77/31, crowded 5/12), seeds 0-3 / 4-7, off -> 0.4: "
                                          "moving tracks ending persistent 0.816 -> 0.827 / 0.808 -> 0.830 "
                                          "(seeds 4-7: every log up), static clutter 0.029 -> 0.031 / 0.025 -> "
                                          "0.034, MOTA 0.728 -> 0.725 / 0.730 -> 0.725, IDF1 0.723 -> 0.729 / "
                                          "0.724 -> 0.725, false positives per log 288 -> 350 / 263 -> 352 "
                                          "(scenery clutter); validation (campus 53/44, crowded 41, seeds 0-3, "
                                          "once) 0.824 -> 0.848, clutter 0.032 -> 0.028, MOTA 0.779 -> 0.782, "
                                          "IDF1 0.737 -> 0.735. Span 0.7: tuning 0.824 / 0.031 / 0.726. The line "
                                          "speed only where a chain moves (the motion detector's Redetected "
                                          "keeps the particles' speed): seeds 0-3 / 4-7 0.820 / 0.822, clutter "
                                          "0.027 / 0.031, MOTA 0.731 / 0.727, false positives 287 / 317. The "
                                          "deleter alone: 0.821, 0.028, MOTA 0.726 (seeds 0-3). Session 19 "
                                          "(helper FP9), not kept: an R^2 floor on the line (its speed counts "
                                          "only where x(t), y(t) explains that share of the chain's centroid "
                                          "spread). Seed 0, crowded 5 / campus 77 / crowded 12: in the scans "
                                          "where the line speed decides (it >= 0.5 m/s > the particles'), "
                                          "persistent tracks on clutter have median R^2 0.27-0.37 (45-71 % of those "
                                          "scans on single-return measurements), persistent moving tracks 0.61-0.81. "
                                          "Tuning seeds 0-3 (HEAD 0.827 / clutter 0.031 / MOTA 0.725 / IDF1 "
                                          "0.729 / false positives 350 a log): floor 0.25 0.831 / 0.030 / 0.726 "
                                          "/ 0.720 / 346; 0.35 0.828 / 0.029 / 0.726 / 0.726 / 323 (seeds 4-7, "
                                          "HEAD 0.830 / 0.034 / 0.725 / 0.725 / 352: 0.823 / 0.029 / 0.725 / "
                                          "0.723 / 328); 0.5 0.814 / 0.027 / 0.725 / 0.726 / 299; 0.5 on "
                                          "single-return chains only 0.827 / 0.030 / 0.725 / 0.718 / 319. Each "
                                          "false positive cut comes back as a miss (MOTA flat). The line's "
                                          "direction against the particles' velocity does not separate them "
                                          "(cos > 0 in 51-80 % of the clutter tracks' deciding scans, 76-82 % "
                                          "of the walkers')")
    chain_min_displacement_m: float = Field(0.4, ge=0, description="... displacement over that span")
    chain_line_tol_m: float = Field(0.25, ge=0, description="... every sample within this of the line (a walker's "
                                    "centroid swings with its legs). Session 20 (helper TRK10): the far walkers' "
                                    "tracks that never end persistent fail the chain test at 70 % of their "
                                    "updates, by youth (no sample 0.75 s old) at 33 %, this line test at 27 %; "
                                    "tuning seeds 0-3, 0.35 / 0.45: MOTA 0.725 -> 0.727 / 0.720, moving "
                                    "persistent 0.827 -> 0.831 / 0.827, clutter 0.031 -> 0.032 / 0.036")
    chain_min_fill: float = Field(0.6, ge=0, le=1, description="share of the span's scans a chain must be linked")
    chain_vacated_m: float = Field(0.3, gt=0, description="radius around the chain's old place that must be seen "
                                   "empty now")
    chain_max_radius_m: float = Field(0.5, gt=0, description="larger measurements never move. Removed: letting "
                                      "those up to 3.0 m move when both end returns moved as the centroid did "
                                      "(within 0.3 m; cars): tuning MOTA 0.700 vs 0.704, static clutter persistent "
                                      "0.045 vs 0.039")
    chain_large_max_radius_m: float = Field(0.0, ge=0, description="measurements larger than chain_max_radius_m "
                                            "up to this move by their outline (MotionChains: the chain's line "
                                            "test on the centroid, then chain_outline_min_vacated of the old "
                                            "measurement's outline seen empty now; a car's centroid lies hidden "
                                            "inside it, a wall's or parked car's old outline still returns the "
                                            "laser). Session 9, tracker replay (seeds 0/1; tuning campus 12/77/31 + "
                                            "crowded 5/12, validation campus 53/44 + crowded 41), 3.0 m: with "
                                            "chain_large_min_p_dynamic 0.3 tuning MOTA 0.704 -> 0.704; with 0 "
                                            "0.704 -> 0.717 (seeds 0-3: 0.701 -> 0.707, misses -5 %, false "
                                            "positives +10 %, moving tracks ending persistent 0.786 -> 0.808, "
                                            "static 0.042 -> 0.042) but validation 0.773 -> 0.757 (every log "
                                            "down, false positives +19 %, static clutter persistent 0.037 -> "
                                            "0.046, crowded 41 0.059); with 0 and chain_outline_min_vacated 0.5 "
                                            "tuning 0.704. On campus 12 / crowded 12 the outline test passed 35-55 "
                                            "% of moving cars' and bikes' tries, 1-2 % of scenery's. datmo "
                                            "overtakes unchanged (never fires there). Session 20 (helper TRK10; "
                                            "21 of the 80 moving tracks not ending persistent at seed 0 are cars at "
                                            "~28 m with ~5 returns), 3.0 m on HEAD, tuning seeds 0-3 / 4-7: MOTA "
                                            "0.725 -> 0.729 / 0.725 -> 0.725, IDF1 0.729 -> 0.728 / 0.725 -> 0.722, "
                                            "moving persistent 0.827 -> 0.836 / 0.830 -> 0.836, clutter 0.031 -> "
                                            "0.032 / 0.034 -> 0.033, false positives 350 -> 357 / 352 -> 381 (with "
                                            "chain_large_min_p_dynamic 0, seeds 0-3: 0.725, 0.841, clutter 0.037, "
                                            "390): within seed noise. 0: off")
    chain_outline_min_vacated: float = Field(0.25, ge=0, le=1, description="... share of the old outline's 8 kept "
                                             "returns that must be seen empty now (at least 2)")
    chain_large_min_p_dynamic: float = Field(0.3, ge=0, le=1, description="... mean P(dynamic) floor of those "
                                             "measurements (in place of chain_min_p_dynamic: a slow car's is ~0)")
    withhold_ratio: float = Field(0.5, ge=0, le=1, description="a track updated by measurements that are not "
                                  "dynamic and smaller in radius than this times its extent (the extent when "
                                  "that began), for withhold_after_s, emits no observation; it is updated all "
                                  "the same (measurements.withheld_fragments: the few static returns a track "
                                  "keeps after its car has gone; 0: off). Session 10, tracker replay, tracker "
                                  "seeds 0/1 (the tracker's state is unchanged: per seed the difference is the "
                                  "rule's alone), 0 -> 0.5 with 0.15 m and 0.2 s: tuning (campus 12/77/31, "
                                  "crowded 5/12) mean confirmed moving MOTA 0.704 -> 0.712 (10 of 10 log-seeds "
                                  "up), IDF1 0.712 -> 0.715, false positives -29 %, misses +2 %, moving tracks "
                                  "ending persistent 0.787 -> 0.782, static clutter 0.039 -> 0.037; validation "
                                  "(campus 53/44, crowded 41) 0.773 -> 0.775 (0.729/0.839/0.749 -> "
                                  "0.737/0.837/0.753), IDF1 0.739 -> 0.739, false positives -33 %, moving "
                                  "persistent 0.836 -> 0.831, static 0.037 -> 0.030; datmo overtakes box RMS "
                                  "0.288 -> 0.135 m at tracker seed 0, seeds 0-3 0.269 -> 0.163 "
                                  "(0.135/0.131/0.192/0.194), within 1 m >= 94 %, coverage 71 -> 60 %. Against "
                                  "the decayed extent instead of the run's: tuning 0.710, validation 0.778, "
                                  "datmo 0.211 (coverage 64 %); ratio 0.3 there: 0.710 / 0.777 / 0.223; after "
                                  "0.3 s: 0.709-0.710, datmo 0.233; after 0 s: tuning 0.686 (walkers' standing "
                                  "legs), datmo 0.181. Coasting instead (the track not updated by such "
                                  "measurements): car-sized tracks only (extent >= 0.8 m) tuning 0.691 (static "
                                  "measurements only 0.700), datmo unchanged (its cars are 0.2-0.5 m in extent); "
                                  "from 0.15 m 0.685 (0.677 also requiring P(Persistent) < 0.95 before the scan; "
                                  "with 0.3 s 0.703, validation 0.774 but moving persistent 0.836 -> 0.803: "
                                  "standing walkers' tracks end by rule (a)), datmo 0.143 but coverage 56 %; "
                                  "also requiring fewer than 0.25 x the track's recent most returns, or a track "
                                  "speed >= 1.5 m/s: datmo 0.218 / 0.262")
    withhold_min_extent_m: float = Field(0.15, ge=0, description="... tracks of at least this extent")
    withhold_after_s: float = Field(0.2, ge=0, description="... for at least this long (a walker's standing leg "
                                    "is such a fragment for a moment)")
    random_state: int = 0
    # session 13 (helper CROWD): walkers abreast (tracking/tracker.py split_pairs)
    pair_span_m: float = Field(0.0, ge=0, description="a measurement whose end returns lie this far apart or more "
                               "(up to pair_max_span_m), claimed only by pedestrian-sized tracks, is cut in two "
                               "walker-sized runs; the run that updates no track may start one (0: off). Why: "
                               "walkers of a group abreast (0.55 m) are one segment and one track sits between "
                               "them: 48 % of the tuning logs' misses. Tracker replay seeds 0-3, 0.55 with the "
                               "defaults below: MOTA tuning (campus 12/77/31, crowded 5/12) 0.720 -> 0.749, "
                               "validation (campus 53/44, crowded 41) 0.779 -> 0.795 (every log up or equal), "
                               "IDF1 0.724 -> 0.739 / 0.731 -> 0.737, false positives +26 %, static clutter "
                               "persistent 0.029 -> 0.025 / 0.027 -> 0.019, but moving tracks ending persistent "
                               "0.789 -> 0.776 / 0.820 -> 0.792: not a default (tracking/tracker.py, session 13). "
                               "With pair_inherit_persistency and pair_max_cos 0.7 (session 14, PAIR2), 0 -> "
                               "0.55, seeds 0-3: MOTA 0.720 -> 0.744 / 0.779 -> 0.800 (every log up), IDF1 0.724 "
                               "-> 0.728 / 0.731 -> 0.736, moving persistent 0.789 -> 0.816 / 0.820 -> 0.827, "
                               "static clutter 0.029 -> 0.029 / 0.027 -> 0.028 (every log <= 0.041), false "
                               "positives per log 281 -> 375 / 254 -> 299, misses 2430 -> 2100 / 2067 -> 1747; "
                               "seeds 4-7 too (8 seeds): MOTA 0.722 -> 0.744 / 0.779 -> 0.800, moving persistent "
                               "0.798 -> 0.807 / 0.814 -> 0.826; tracker replay CPU ~0.29 -> ~0.38 ms per scan "
                               "(more tracks); campus 3201/3202 downstream (persistent tracks 656 -> 719): labels "
                               "in CV 95.31 -> 95.14, laser SVM UL 97.13 -> 96.99, combined 98.90 -> 98.97, Fig. 8 "
                               "at 100 % 92.3 -> 91.7, all within one fold sd. Reproduce pair 3001/3002 (lead, "
                               "measured once, not tuned on): persistent tracks 545 -> 600, labels in CV 96.66 -> "
                               "95.75 (below the paper's 96.22), laser SVM UL 96.4 -> 96.8, combined 99.0 -> 98.9, "
                               "Table 8 97.5 -> 98.1, Fig. 6 EM 96.9 -> 96.0, Fig. 8 lowest 93.4 -> 93.2: not the "
                               "default until the labeller handles the extra walker tracks. Session 15 (PAIR3): "
                               "the loss was the heirs' (pair_inherit_persistency: mostly tracks off their walker "
                               "keeping an inherited verdict); with the heir rule there (tracker.py) it was measured again. "
                               "Off -> 0.55, tuning pairs, labels (EM on all stamped persistent tracks, track "
                               "accuracy) mean of tracker seeds 0-4: 3201/3202 95.71 -> 96.09, 3401/3402 94.93 -> "
                               "95.23; fast CV at seed 0 (labels / laser SVM UL / combined / Fig. 8 at 100 %): "
                               "3201/3202 95.31 -> 96.34, 97.13 -> 96.91, 98.90 -> 98.86, 95.9 -> 96.4; 3401/3402 "
                               "96.58 -> 95.69 (seed 0 off is that pair's best: seeds 1-4 94.4-94.9), 94.68 -> "
                               "94.73, 97.63 -> 97.66, 93.7 -> 93.7 (persistent tracks 656 -> 703, 581 -> 630); "
                               "tracker replay seeds 0-3: MOTA 0.720 -> 0.741 / 0.779 -> 0.799, moving persistent "
                               "0.789 -> 0.799 / 0.820 -> 0.810, static clutter 0.029 -> 0.025 / 0.027 -> 0.023; "
                               "second held-out pair 3101/3102 (reproduce without online, once): persistent tracks "
                               "635 -> 656, labels in CV 96.31 -> 97.22, laser SVM UL 94.4 -> 95.0, vision 97.1 -> "
                               "97.5, combined 97.3 -> 97.5, Table 7 96.0 -> 96.0, Table 8 94.5 -> 93.9, Fig. 6 EM "
                               "97.1 -> 97.8, Fig. 8 self-supervised 96.3/94.2/92.6/91.7/90.5/89.7 -> "
                               "96.4/93.4/92.4/90.5/89.1/89.9 (each within one fold sd). With session 15's labeller "
                               "(clustering.hide_*), lead, off -> 0.55: 3101/3102 labels 96.84 -> 97.03, laser SVM "
                               "UL 94.8 -> 95.2, combined 97.8 -> 97.9, Fig. 8 lowest 90.1 -> 89.8 (at 80 %); "
                               "reproduce pair 3001/3002 (553 -> 590 persistent tracks) labels in CV 96.20 -> 95.53 "
                               "(below the paper's 96.22), combined 99.1 -> 99.0, Fig. 8 lowest 93.4 -> 92.9: stays off. "
                               "Session 16's labeller (censored extents), tuning pairs only, fast CV, off -> 0.55: "
                               "labels 97.27 -> 97.26 (3201/3202) and 98.64 -> 97.24 (3401/3402), combined 98.69 -> "
                               "98.86 and 97.90 -> 98.09: stays off")
    pair_max_span_m: float = Field(1.2, gt=0, description="... at most this far apart")
    pair_min_sep_m: float = Field(0.4, ge=0, description="... the runs' centroids at least this far apart")
    pair_part_max_span_m: float = Field(0.6, gt=0, description="... each run's end returns at most this far apart")
    pair_claim_m: float = Field(0.5, gt=0, description="... a track claims it with a return this close to its mean")
    pair_exclusion_m: float = Field(0.3, ge=0, description="... a run starts no track this close to a track's mean "
                                    "(claimed tracks up to 0.7 m, seeds 0/1, campus 12 / crowded 5: 0.2 MOTA 0.754 / 0.695, false "
                                    "positives 138 / 886; 0.3 0.755 / 0.697, 149 / 753)")
    pair_grace_s: float = Field(0.76, ge=0, description="... a track started on a run is no duplicate (rule (d)) "
                                "for this long: two walkers 0.55 m abreast lie within duplicate_m at times (0: "
                                "crowded 5 moving tracks ending persistent 0.745 -> 0.574, the runs' tracks deleted "
                                "within ~4 scans)")
    pair_min_gap_m: float = Field(0.0, ge=0, description="... the two returns beside the cut at least this far "
                                  "apart and twice the measurement's median spacing (two bodies, not a bike's "
                                  "frame or a car's side; 0: not checked). 0.1: campus 77 0.726, crowded 5 0.678 "
                                  "against 0.766 / 0.699 without (seeds 0/1): most pairs' inner legs are closer")
    pair_max_extent_m: float = Field(0.5, gt=0, description="... claiming tracks of at most this extent (in place "
                                     "of peel_max_extent_m, also for the initiator's rule on the runs: a car's "
                                     "corner is 0.5-0.7 m in radius, a pair's measurement ~0.45). 0.7 and no "
                                     "maximum-speed test, seeds 0-3: tuning 0.745, validation 0.791, false "
                                     "positives 450 per log against 342 (second tracks on cars and bikes)")
    # session 14 (helper PAIR2): the cut run's new track takes after its parent (tracking/tracker.py)
    pair_inherit_persistency: bool = Field(True, description="a track started on a cut run whose parent (the "
                                           "nearest pedestrian-sized track within pair_parent_m: the pair's track) "
                                           "is established takes the parent's P maximum once it has had "
                                           "pair_inherit_min_redetected Redetected observations of its own within "
                                           "persistency.min_age_s of its start: it was one moving object with its "
                                           "parent, and had to earn persistency from scratch (False: it does). "
                                           "Tracker replay seeds 0-3, pair_span_m 0.55, pair_max_cos 1, without -> "
                                           "with (4): MOTA tuning 0.749 -> 0.746, validation 0.795 -> 0.796, moving "
                                           "tracks ending persistent 0.776 -> 0.797 / 0.792 -> 0.823 (pairs off: "
                                           "0.789 / 0.820), static clutter persistent 0.025 -> 0.029 / 0.019 -> "
                                           "0.019. Tried: the parent's velocity particles and weights as well as "
                                           "its P and P maximum, at the start: MOTA 0.733 / 0.789, moving 0.806 / "
                                           "0.822, clutter campus 12 0.052; the velocity particles alone: MOTA 0.738 "
                                           "/ 0.790, moving 0.760 / 0.795 (crowded 5 0.702 -> 0.676: a run's track "
                                           "with a walker's velocity lives on where a spurious cut's died); a run's "
                                           "track splittable while younger than split_min_scans (its pair cut "
                                           "again at once): MOTA 0.744 / 0.796, moving 0.778 / 0.789 (no change). Session 15 (PAIR3): "
                                           "the P maximum is taken at the heir's first update from min_age_s on and "
                                           "only while its mean lies within pair_parent_m of its parent's (still "
                                           "beside it); one lost younger or left behind (a run on a thing the walker "
                                           "passed, a track slid onto scenery) earns its verdict alone. Tuning pairs "
                                           "3201/3202 + 3401/3402, tracker seeds 0-2: heirs 253 -> 176, mislabelled "
                                           "30 -> 3 (27 of the 30 mostly off their walker); tracker replay seeds 0-3 "
                                           "at pair_span_m 0.55: MOTA 0.744 -> 0.741 / 0.800 -> 0.799, moving "
                                           "persistent 0.816 -> 0.799 / 0.827 -> 0.810, static clutter 0.029 -> "
                                           "0.025 / 0.028 -> 0.023 (tracking/tracker.py, session 15)")
    pair_inherit_min_redetected: int = Field(4, ge=1, description="... that many (the first, at its start, "
                                             "counts), same runs: 2: moving persistent 0.799 / 0.827, static "
                                             "clutter 0.041 / 0.026 (crowded 12 0.052), MOTA 0.740 / 0.795; P "
                                             "maximum and P at its start, no count: 0.803 / 0.830, clutter 0.046 / "
                                             "0.031 (crowded 12 0.061), MOTA 0.737 / 0.793; 4 but the P maximum "
                                             "taken only at its first update from min_age_s on (a run's track "
                                             "observed for less ends as it would): 0.792 / 0.814, MOTA 0.746 / 0.796")
    pair_parent_m: float = Field(1.2, gt=0, description="... the parent lies this close to the run's centroid")
    pair_max_cos: float = Field(0.7, gt=0, le=1, description="a measurement is cut only when its runs' "
                                "centroids lie abreast of every claiming track at least pair_dir_min_speed_mps "
                                "fast: |cos| of the angle between their offset and its velocity at most this (1: "
                                "not checked). Why: a walker seen from the side, legs apart in mid-stride, spans "
                                "0.5-0.65 m along its way (its cut run started a false track, and two passing "
                                "walkers swapped identities in test_tracker). Seeds 0-3 with the two above, 1 / "
                                "0.85 / 0.7 / 0.5: MOTA tuning 0.746 / 0.741 / 0.744 / 0.735, validation 0.796 / "
                                "0.795 / 0.800 / 0.796, moving persistent 0.797 / 0.799 / 0.816 / 0.799 and 0.823 "
                                "/ 0.828 / 0.827 / 0.816; seeds 4-7, 1 / 0.7: MOTA 0.743 / 0.744 and 0.793 / "
                                "0.800, moving persistent 0.791 / 0.797 and 0.829 / 0.826, false positives per "
                                "log 385 / 331 and 385 / 343")
    pair_dir_min_speed_mps: float = Field(0.5, ge=0, description="... tracks at least this fast")
    centre_inherit_with_pairs: bool = Field(False, description="centre_inherit also with pair_span_m on (False: "
                                            "with the pairs' cut on, only the cut runs' tracks are heirs): a "
                                            "second walker whose returns are a measurement of their own (a beam "
                                            "between the two hits the background) gets its track from the centre "
                                            "rule, not from a cut. Session 21 (helper PAIR11), tracker replay, "
                                            "tuning logs, seeds 0-3 / 4-7, all with the pair switches (centre "
                                            "0.4, explained 0.3, centre_inherit, pair_span_m 0.55; HEAD without "
                                            "them: MOTA 0.732 / 0.731, IDF1 0.732 / 0.728, false positives a log "
                                            "288 / 300, moving persistent 0.825 / 0.829, clutter 0.021 / 0.024): "
                                            "switches alone 0.758 / 0.758, 0.724 / 0.729, 397 / 404, 0.767 / "
                                            "0.759, 0.022 / 0.021; + this 0.759 / 0.754, 0.720 / 0.719, 445 / 483, "
                                            "0.816 / 0.799, 0.021 / 0.023; + this + centre_heir_walkers + "
                                            "init_centre_max_cos 0.7: 0.758 / 0.761, 0.733 / 0.733, 369 / 387, "
                                            "0.811 / 0.802, 0.022 / 0.021. Validation once (campus 53/44, crowded "
                                            "41, seeds 0-3; HEAD 0.783, moving persistent 0.842, clutter 0.022): "
                                            "switches alone 0.789, 0.700, 0.029; + the three 0.785, 0.795, 0.034. "
                                            "Downstream, the three + switches re-streamed (tracker seed 0, fast CV, "
                                            "HEAD -> on): 3401/3402 persistent stamped tracks 595 -> 671 "
                                            "(pedestrians 273 -> 341), labels 96.19 +- 0.82 -> 96.39 +- 0.03, "
                                            "combined UL 98.13 -> 98.25, laser SVM UL 96.30 -> 96.17; 3201/3202 "
                                            "661 -> 743 (302 -> 391), labels 97.79 +- 0.40 -> 97.37 +- 0.24, "
                                            "combined UL 98.88 -> 99.06, laser SVM UL 97.63 -> 97.47. Off: no "
                                            "MOTA gain beyond the switches' own, moving persistent below HEAD's")
    # session 22 (lead): a new track's measurements from before its birth (tracking/backfill.py)
    backfill_s: float = Field(2.0, ge=0, description="once a track is backfill_fit_s old, the scans up to this long "
                              "before its birth are walked back along the line of its first updates, and the "
                              "measurement no track took nearest that line (within backfill_gate_m) in each is "
                              "reported as the track's (observations.parquet's backfilled rows; the filter, HMM "
                              "and verdicts are unchanged; 0: off). Tracker replays, tuning logs, seeds 0-3 / 4-7: "
                              "MOTA 0.732 -> 0.775 / 0.731 -> 0.775, IDF1 0.732 -> 0.752 / 0.728 -> 0.746; "
                              "validation seeds 0-3 0.783 -> 0.815 (tracking/backfill.py has the figures)")
    backfill_fit_s: float = Field(0.6, gt=0, description="... the span of first updates the line is fitted to (at "
                                  "least 4 updates over 0.3 s)")
    backfill_gate_m: float = Field(0.5, gt=0, description="... how far from the line a measurement may lie")
    backfill_max_missed: int = Field(8, ge=1, description="... the walk ends after this many scans in a row without one")


class PersistencyConfig(_Section):
    """2-state HMM of eq. (1); A comes from the design profile."""

    c1: float = Field(0.8, gt=0, lt=1)
    c2: float = Field(0.6, gt=0, lt=1)
    prior_persistent: float = Field(0.5, gt=0, lt=1)
    threshold: float = Field(0.5, gt=0, lt=1, description="a finished track is persistent when its persistency reaches this")
    min_age_s: float = Field(0.76, gt=0, description="persistency = max P(Persistent) over the HMM steps at "
                             "which the track is at least this old (s since its first step). 0.76 = 28.5 laser "
                             "periods at 37.5 Hz: steps k >= 30 there, as tuned on the simulated logs (a static "
                             "thing's burst of false alarms in a new track's first ~10 scans decided the "
                             "verdict at k >= 10); k >= 11 on the 12.8 Hz datmo bags")
    young_min_scans: int = Field(8, ge=0, description="a track last updated younger than min_age_s (only coasting "
                                 "steps in the verdict's window) with at least this many updates is persistent when "
                                 "P after its last update reaches threshold (0: off; HMMPersistency's docstring). "
                                 "Session 11 offline, tracker seeds 0/1, tuning / validation: moving tracks ending "
                                 "persistent 0.782 -> 0.797 / 0.829 -> 0.834, clutter 0.037 / 0.025 unchanged, "
                                 "MOTA +0.002 / +0.001; 1: clutter 0.029 on validation")


class StampConfig(_Section):
    """Stamps (§4.2): ICP alignment + multi-level occupancy grid; ``build_stamp`` keywords."""

    res0_m: float = Field(0.15, gt=0, description="finest cell size (Res0)")
    n_levels: int = Field(3, ge=1, description="L levels, each cell twice the finer one")
    size_cells: int = Field(80, ge=4, description="cells per side at level 0 (80, 40, 20)")
    threshold: float = Field(0.5, gt=0, lt=1, description="Thres on the cell posterior")
    p_occupied: float = Field(0.7, gt=0.5, lt=1, description="sensor model: cell with a return")
    p_free: float = Field(0.3, gt=0, lt=0.5, description="sensor model: cell a beam crossed. 0.3 = "
                          "1 - p_occupied: a cell is occupied only when more scans hit it than crossed it, "
                          "which carves the returns an alignment error put in front of the outline. Two "
                          "held-out campus logs (3101/3102, 522 moving tracks), p_free 0.4 -> 0.3: "
                          "true-class-Gaussian ceiling of the 9 features 89.7/93.8 -> 90.4/94.2 %; Fig. 6 "
                          "best subset per log, free EM 80.9/82.5 -> 79.8/84.2, hierarchical 83.7/86.7 -> "
                          "85.1/86.2, spectral 83.3/85.8 -> 84.4/86.7 (both logs pooled: EM 83.0 -> 84.5, "
                          "hierarchical 85.1 -> 84.9, spectral 83.3 -> 83.5). 0.2: ceiling 91.5/94.2 but a "
                          "pedestrian stamp carved empty; 0.45/0.49: pooled ceiling 90.4/90.0")
    icp_max_iterations: int = Field(50, ge=1)
    icp_max_correspondence_m: float = Field(0.5, gt=0)
    icp_tolerance: float = Field(1e-4, gt=0, description="ICP increment bound (m and rad)")
    min_points: int = Field(3, ge=3, description="segments with fewer returns are skipped")
    icp_fallback_previous: bool = Field(True, description="a segment the accumulated reference "
                                        "cannot hold is aligned onto the last aligned segment")
    icp_min_inlier_fraction: float = Field(0.8, ge=0, le=1, description="a segment ICP aligned with fewer of its "
                                           "returns within icp_max_correspondence_m of the reference is left out "
                                           "(another object merged into it; 0: every converged segment goes in). "
                                           "Held-out campus 3101/3102 (555 moving persistent tracks; design-start "
                                           "EM from the design seeds 0-4 rebuilt the same way), 0 -> 0.8: "
                                           "true-class-Gaussian ceiling 90.8 -> 92.3 %, design-start EM best "
                                           "subset 86.8 -> 88.6 %, unsupervised labels (shipped profile) 97.5 "
                                           "either way; 0.6 / 0.9 / 1.0: EM 88.5 / 88.3 / 87.6. Campus 44/53 "
                                           "(472 tracks), 0 -> 0.8: ceiling 90.0 -> 91.1, EM 87.5 -> 89.6, labels "
                                           "94.9 either way")
    alignment: str = Field("sharpest", pattern="^(icp|motion|sharpest)$",
                           description="segments aligned by ICP, by the track's smoothed motion "
                           "(stamps/motion.py; every segment, also 1-2 returns), or both and "
                           "ICP kept when its returns hold fewer level-0 cells than the motion alignment of the same "
                           "segments (stamps/build.py _icp_is_sharper)")
    motion_window_s: float = Field(1.0, gt=0, description="motion alignment: smoothing window")
    motion_max_residual_m: float = Field(0.5, ge=0, description="motion alignment: a segment whose centroid lies "
                                         "farther than this from the smoothed track (stamps/motion.py) is left out "
                                         "(another object's returns in the track; 0: none). With "
                                         "icp_min_inlier_fraction 0.8, 0 -> 0.5: campus 3101/3102 ceiling 92.3 -> "
                                         "92.6 %, design-start EM 88.6 -> 89.0 %; campus 44/53 91.1 -> 91.3 %, "
                                         "89.6 -> 90.7 %; unsupervised labels unchanged (97.5, 94.9). 0.8: "
                                         "3101/3102 92.6 / 88.8 %")
    max_speed_source: str = Field("robust", pattern="^(robust|tracker)$",
                                  description="9th feature: robust (stamps/speed.py) or the "
                                  "tracker's largest per-update speed")
    speed_window_s: float = Field(2.0, gt=0, description="robust max speed: time span of a speed")
    speed_quantile: float = Field(0.9, ge=0, le=1, description="robust max speed: percentile")
    speed_consistency_tol_m: float | None = Field(
        0.3, ge=0, description="robust max speed: a 2 s span counts only if its segment centroids lie within this RMS "
        "(plus speed_consistency_extent_share x the track's median segment size) of their least-squares line in time; "
        "none does: the median span speed (stamps/speed.py; null: every span counts, as before). Spans over a hop (a "
        "track coasting through a 0.3-1 s miss, picked up again 4-9 m away on clutter or another walker) are steps, "
        "not lines. Session 12 (SPIKE), laser-only streams, true moving stamped tracks, null -> 0.3 (+0.5 x size): "
        "pedestrians above 3 m/s campus 3201/3202 15 -> 9 of 285, 3401/3402 29 -> 13 of 262, design seeds 0-4 "
        "(p_bike_ahead 0.25 logs) 27 -> 20 of 512; bikes above 3 m/s unchanged or up (83.9 -> 85.5, 80.0, 79.0 %); "
        "bikes whose max speed drops by over 10 %: 2/62, 0/45, 3/124 (impure tracks, 43-66 % on the bike; one "
        "3.76 -> 2.82 m/s, true 4.96), cars 1/271, 2/250, 2/499; median error to the true object's max speed "
        "bikes 0.32 -> 0.29, 0.45 -> 0.38, 0.31 -> 0.31 m/s. Fig. 6 EM on max speed alone (design prior, shipped "
        "profile): 79.8 -> 81.2 (3201/3202), 74.3 -> 78.5 % (3401/3402). A fixed 0.5 m without the size term: "
        "the same pedestrians, 4-4.5 % of vehicles drop (a car's visible outline slides along its body). The rest "
        "above 3 m/s: mostly tracks shorter than 2 s (whole-span mean; a minimum span of 1 s dropped 15 % of "
        "the bikes, which are short-tracked too)")
    speed_consistency_extent_share: float = Field(
        0.5, ge=0, description="robust max speed: share of the track's median segment size (bounding-box diagonal) "
        "added to speed_consistency_tol_m (0.25 with 0.4 m: the same pedestrians on 3201/3202, vehicles "
        "dropping 1.2 instead of 0.9 %)")

    def build_kwargs(self) -> dict:
        """Keyword arguments of ``trackstamp.stamps.build.build_stamp``."""
        return self.model_dump(exclude={"max_speed_source", "speed_window_s", "speed_quantile",
                                        "speed_consistency_tol_m", "speed_consistency_extent_share"})

    def speed_kwargs(self) -> dict:
        """Keyword arguments of ``trackstamp.stamps.speed.robust_max_speed``."""
        return {"window_s": self.speed_window_s, "quantile": self.speed_quantile,
                "consistency_tol_m": self.speed_consistency_tol_m,
                "consistency_extent_share": self.speed_consistency_extent_share}


class ClusteringConfig(_Section):
    """Unsupervised labels and the subset search (§4.4)."""

    method: str = Field("em", pattern="^(em|hierarchical|spectral|vbgmm)$")
    n_classes: int = Field(3, ge=2)
    n_init: int = Field(3, ge=1, description="EM starts of each kind (k-means and random)")
    em_init: str = Field("anchored", pattern="^(free|prototypes|anchored)$",
                         description="unsupervised labels: free EM starts, one start at the "
                                     "profile's prototypes, or MAP EM anchored to the profile's "
                                     "class Gaussians (label_tracks init=)")
    prior_strength: float = Field(100.0, ge=0, description="anchored EM: the profile's class "
                                  "Gaussians count as this many tracks per component")
    prior_share: float | None = Field(
        0.45, ge=0, description="unsupervised labels, anchored EM: the prior counts as at least this share of the "
        "tracks clustered (max(prior_strength, share * n) tracks per component; None: prior_strength only). 0.45: "
        "what prior_strength 100 is on a design log (~225 tracks), so labelling more tracks at once does not "
        "loosen the anchor (learning/unsupervised.py). Reproduce plan, CV by track, off -> 0.45: tuning pair campus "
        "3201/3202 labels 94.5 -> 95.0, laser SVM UL 96.4 -> 96.8, combined 98.9 -> 99.0; held-out 3101/3102 "
        "labels 96.9 -> 97.0, laser SVM 94.0 -> 94.4, combined 96.0 -> 97.3, bikes called car 13 -> 0 %; fresh "
        "3401/3402 labels 94.3 -> 94.2, laser SVM 94.4 -> 94.4, combined 97.6 -> 97.6")
    min_posterior: float = Field(0.0, ge=0, le=1, description="unsupervised labels: a track whose "
                                 "largest class posterior is below this stays unlabelled (0: label all)")
    hide_along_max_returns: float | None = Field(
        2.5, ge=0, description="unsupervised labels, anchored EM: a track seen end-on (end_on_cos >= "
        "hide_along_min_cos) with at most this median number of returns per segment is labelled without its "
        "along_extent (one or two returns measure no length; learning/unsupervised.py hidden_cells; needs the "
        "tracks' VIEW_FEATURE_NAMES columns, else nothing is hidden; None: off)")
    hide_along_min_cos: float = Field(0.9, ge=0, le=1, description="unsupervised labels: the end_on_cos from which a "
                                      "track counts as seen end-on (hide_along_*)")
    hide_along_max_m: float | None = Field(
        0.1, ge=0, description="unsupervised labels: a track seen end-on whose along_extent is at most this (m: the "
        "depth of its rear, not its length) is labelled without it (None: off)")
    hide_speed_max_span_s: float | None = Field(
        1.0, ge=0, description="unsupervised labels: a track whose segments span less than this (s; under half the "
        "speed window, its max speed is a whole-span mean) is labelled without its max_speed (None: off)")
    censor_extents_min_occluded: float | None = Field(
        0.9, ge=0, le=1, description="unsupervised labels, anchored EM: a track with at least this share of its "
        "segments edge-occluded (occluded_frac: the beam beside an end hits something nearer, or the end is the "
        "field of view's) has its across / along extents taken as lower bounds (censored; learning/unsupervised.py "
        "censored_cells). Needs the front end's per-observation flags (TrackBuffer.edge_occluded), else nothing is "
        "censored; None: off")
    subset_selection: str = Field("transfer", pattern="^(insample|transfer)$",
                                  description="design: subset by in-sample accuracy (the paper) or "
                                  "by leave-one-log-out transfer of the anchored mixture")
    log_features: list[str] = Field(["min_num_cells", "max_num_cells", "max_speed", "across_extent", "along_extent",
                                     "median_range"],
                                    description="design: features taken as log(1 + x) before scaling")
    search_features: list[str] = Field(["min_asp_ratio", "max_asp_ratio", "min_compact", "max_compact",
                                        "min_connect", "max_connect", "min_num_cells", "max_num_cells",
                                        "max_speed", "across_extent", "along_extent", "median_range"],
                                       description="design: the features whose subsets are searched (the "
                                       "paper's 9 and the motion-frame extents, stamps/features.py); a "
                                       "covariate among them (median_range) is appended to every subset, "
                                       "not searched (transfer selection)")
    forced_features: list[str] = Field([], description="design: search_features put in every subset searched "
                                       "(learning/selection.py transfer_search forced; []: none). Off: max_speed forced picks {max_speed, "
                                       "across, along} (+ median range); against the speed-free rebuild, labels 94.9 -> 95.2 / "
                                       "94.4 -> 94.9 % on tuning pairs 3201/3202 / 3401/3402 and 97.2 -> 98.0 on 3101/3102, "
                                       "combined UL 98.8 -> 98.8 / 97.6 -> 97.7 / 97.5 -> 97.8, but combined bike recall 93 -> "
                                       "93 / 85 -> 83 / 90 -> 89 % (bikes called car 2 -> 2 / 1 -> 2 / 0 -> 2), demo seed 2026 "
                                       "labels 97.8 -> 96.3 % of its persistent tracks, its end-on bike (track 723) still "
                                       "pedestrian (learning/selection.py)")
    subset_rule: str = Field("balanced_one_se", pattern="^(best|one_se|balanced_one_se)$",
                             description="design, transfer selection: the best subset, the smallest within "
                             "one standard error of the best (one_se), or the same on the balanced accuracy, "
                             "the mean of the class recalls (balanced_one_se; learning/selection.py). "
                             "Measured (5 design logs, seeds 0-4, 924 labelled tracks, 79 bikes): one_se "
                             "picks {max_asp_ratio, across, along} (leave-one-log-out bike recall 87.3 %, "
                             "balanced 93.0 %), balanced_one_se {max_speed, across, along} (92.4 %, 94.2 %; "
                             "pooled accuracy 95.0 vs 94.9 %); in a class-stratified bootstrap of the design "
                             "tracks its pick repeats in 44 % of replicates, one_se's in 14 %. Held out "
                             "(campus 3101+3102, 600 s, 569 moving persistent tracks, 37 bikes), unsupervised "
                             "labels one_se -> balanced_one_se: 95.96 -> 96.14 %, bikes 86.5 -> 91.9 %")
    spectral_k: int = Field(5, ge=1, description="K of the local scale (Zelnik-Manor & Perona)")
    fig6_design_start: bool = Field(True, description="Fig. 6: also run EM started from the design profile's "
                                    "class Gaussians (experiments/fig6.py) and report it as the figure's EM; the "
                                    "free EM stays a curve. Needs a profile with design_class_stats")
    fig6_prior_strength: float | None = Field(
        100.0, ge=0, description="Fig. 6: with the design start, also run MAP EM anchored to the design class "
        "Gaussians restricted to each subset (the labeller's AnchoredGaussianMixture), the prior worth this many "
        "tracks per component, and report it as the figure's EM; None: no such curve. Best subset, design-start "
        "ML EM -> prior 25/50/100/200 on campus 3101+3102 (555 tracks; true-class Gaussians 92.6): 89.0 -> "
        "88.3/89.9/91.5/91.5 %; 100 (the labeller's strength) on campus 44+53 (472): 90.7 -> 91.3 % (ceiling 91.3), "
        "on the session-7 reproduce tracks (3001+3002, 500): 85.2 -> 87.8 % (ceiling 90.8)")
    fig6_weight_prior_strength: float = Field(
        100.0, ge=0, description="Fig. 6: the design-prior EM's mixing weights get a Dirichlet prior on the design "
        "classes' shares worth this many tracks (0: free weights, as the labeller's). Why: on max speed alone bikes "
        "and cars are equally fast, the likelihood is flat along how the fast tracks are shared between those two "
        "components, and free weights wander along that ridge (tuning pairs campus 3201/3202 / 3401/3402: car "
        "weight 0.08 / 0.11 for a 0.43 / 0.44 share; the reproduce pair's figure moved 75.7 -> 62.6 when its "
        "tracker change took 4 of 542 tracks out). 0 -> 100 (session 19), tuning pairs, design-prior EM over "
        "the 2047 subsets: best 96.34 / 95.89 both, median 88.71 / 90.52 both, max speed alone 80.13 -> 80.76 / "
        "78.35 -> 79.07; refits without a random 1 % of the tracks (10 each), max speed alone: 79.8-80.3 -> "
        "80.4-80.9 / 78.0-78.7 -> 78.9-79.2")
    fig6_feature_set: str = Field(
        "ours", pattern="^(ours|paper)$", description="Fig. 6 in reproduce (results.json fig6): 'ours' searches the "
        "labeller's search_features (the paper's 9 + the two motion-frame extents: 2047 subsets), the covariates "
        "among them (median_range) appended to every subset of the design EMs, and runs the paper's 9 beside it "
        "(extras.json fig6_paper_features); 'paper': the paper's 9 only (511 subsets). Best subset, paper's 9 -> "
        "ours, in sample (design-prior EM; true-class Gaussian ceiling): campus 3001/3002 90.5 -> 96.6 (90.5 -> 96.8), "
        "3101/3102 91.9 -> 98.2 (92.5 -> 98.6); the labeller's design-chosen subset 95.7 / 97.4 with this EM. All "
        "figures in experiments/fig6.py")
    fig6_log_features: bool = Field(True, description="Fig. 6: take the log_features among the searched ones (cell "
                                    "counts, max speed, extents, range) as log(1 + x) before the search's "
                                    "standardisation, for every method, "
                                    "as the labeller does (the paper does not say how it scaled). Chosen on the design "
                                    "tracks (3 design logs, 564 tracks, best subset raw -> log): hierarchical 79.3 -> "
                                    "82.8, spectral 81.4 -> 83.0, design-start EM 83.7 -> 87.6, free EM 81.2 -> 79.3 %")
    max_components: int = Field(8, ge=2, description="VB-GMM upper bound on the classes")
    n_jobs: int = Field(2, ge=1, description="subset-search worker processes")
    random_state: int = 0

    def label_kwargs(self) -> dict:
        """Keyword arguments of ``trackstamp.learning.unsupervised.label_tracks``."""
        return {"n_components": self.n_classes, "random_state": self.random_state, "n_init": self.n_init,
                "init": self.em_init, "prior_strength": self.prior_strength, "min_posterior": self.min_posterior,
                "prior_share": self.prior_share, "hide_along_max_returns": self.hide_along_max_returns,
                "hide_along_min_cos": self.hide_along_min_cos, "hide_along_max_m": self.hide_along_max_m,
                "hide_speed_max_span_s": self.hide_speed_max_span_s,
                "censor_extents_min_occluded": self.censor_extents_min_occluded}


class ClassifierConfig(_Section):
    """§5.2–5.3: SVM on laser, a vision classifier (the paper's LogitBoost, or the SVM fused by
    default), Bayesian averaging (learning/classifiers.py, learning/fusion.py)."""

    laser_model: str = Field("svm", pattern="^(svm|ld|logitboost)$")
    vision_model: str = Field("svm", pattern="^(svm|ld|logitboost)$",
                              description="the vision classifier fused with the laser (run, online, design "
                              "weights and the CV's combined figures). logitboost: the paper's (Table 2 "
                              "reports it either way). svm: more accurate in the fusion in all three held-out "
                              "comparisons (5-fold CV by track; combined, LogitBoost -> SVM: seeds 3001+3002 "
                              "94.4 -> 96.5 and, with session 4's labels, 95.2 -> 95.9 %; seeds 3101+3102 "
                              "95.6 -> 95.8 %), lower in a self-trained run on the demo log, scored mostly on "
                              "its own training samples (fused persistent 96.8 -> 95.9 %); training on 2,701 "
                              "real ROIs 2.4 s CPU (LogitBoost 2.0), inference 0.5 ms per ROI")
    logitboost_iterations: int = Field(40, ge=1)
    logitboost_iterations_vision: int | None = Field(
        80, ge=1, description="boosting iterations of a LogitBoost on the vision features (Table 2, Fig. 8; None: "
        "logitboost_iterations, the paper's 40, which the laser LogitBoost keeps). With nu 0.5 the paper's 40 "
        "stop early; chosen on campus 3201/3202 among 40 / 80 / 160 (5-fold CV by track, Fig. 8 self-supervised "
        "at 60/80/100 % 90.3/89.8/89.8, 90.9/90.6/89.8, 91.2/90.7/90.0; true-label retraining 90.8/89.9/90.4, "
        "92.2/90.9/90.8, 92.3/91.6/91.2), 80 for half the fitting time of 160. 40 -> 80, Fig. 8 self-supervised "
        "0/20/40/60/80/100 %: tuning 3401/3402 95.9/93.3/91.9/90.0/88.8/88.9 -> 95.9/93.7/92.2/90.6/90.0/89.7, "
        "held-out 3101/3102 95.6/92.8/90.8/88.9/88.3/87.5 -> 95.9/93.4/91.1/89.5/88.4/88.4 (paired +0.2 to +0.9);"
        " vision LogitBoost UL / TL 96.4/97.3 -> 96.3/97.6 and 96.6/97.2 -> 96.6/97.4; twice the fitting time")
    logitboost_max_z: float = Field(4.0, gt=0, description="clip of the working response")
    logitboost_learning_rate_vision: float = Field(
        0.5, gt=0, le=1, description="shrinkage nu of a LogitBoost on the vision features, F += nu f_m (Friedman, "
        "Hastie & Tibshirani 2000; ESL 10.12; 1: the paper's plain steps, which laser LogitBoost keeps). Chosen on "
        "campus 3201/3202 among nu 1 / 0.5 / 0.25 at 40 iterations and nu 1 at 20 (5-fold CV by track, vision "
        "LogitBoost UL / TL 95.3/98.0, 96.6/97.7, 96.5/97.3, 96.0/97.3); held-out 3101/3102, nu 1 -> 0.5: UL 96.4 -> "
        "97.0, TL 97.5 -> 97.7, Fig. 8 self-supervised 95.3/91.7/88.8/87.6/87.8/86.6 -> 95.8/92.8/89.5/88.0/88.2/87.6, "
        "supervised at 100 % corrupted 31.3 -> 28.2. On the laser features nu 0.5 lowered 3101/3102 UL / TL "
        "93.9/95.7 -> 93.3/95.1, hence vision only")
    svm_c: float = Field(1.0, gt=0)
    svm_gamma: float = Field(1.0, gt=0)
    svm_gamma_vision: float | None = Field(None, gt=0, description="RBF gamma of an SVM on the 943 vision "
                                           "features; None: 1 / n_features (LIBSVM's default). The paper's "
                                           "gamma = 1 there gives kernel values ~0 (majority class only)")
    svm_scaling: str = Field("symlog_minmax", pattern="^(symlog_minmax|minmax|standard)$",
                             description="SVM feature scaling before the RBF kernel (learning/classifiers.py): "
                             "symlog_minmax (ours: tails compressed, then LIBSVM's [-1, 1]), minmax (LIBSVM "
                             "svm-scale), standard (z-scores, the previous default)")
    ld_transform_laser: str = Field("symlog", pattern="^(symlog|standard)$",
                                    description="transform of the laser features before a linear discriminant "
                                    "(learning/classifiers.py): symlog (each feature log-compressed, "
                                    "SymLogTransformer, then z-scores) or standard (z-scores only, before "
                                    "session 16). 5-fold CV by track, laser LD UL / TL, tuning pairs 3201/3202 | "
                                    "3401/3402: 90.55 / 91.52 | 88.57 / 90.72 -> 94.07 / 94.60 | 91.87 / 92.40. "
                                    "The vision LD keeps z-scores")
    fusion_weights: str = Field("accuracy", pattern="^(accuracy|likelihood)$",
                                description="how P(M_k) is learned on the design set")
    use_speed_features: bool = Field(True, description="False: drop the laser features derived from the "
                                     "track's velocity: speed, max_speed and the four heading extents "
                                     "(features/laser.py SPEED_FEATURES; Table 8)")
    random_state: int = 0


class SamplesConfig(_Section):
    """§5.1 samples: ROI from a segment (geometry/camera.py) and vision features (features/vision.py)."""

    object_height_prior_m: float = Field(1.8, gt=0, description="class-independent ROI height")
    roi_margin: float = Field(0.15, ge=0, description="ROI growth, fraction of its size per side")
    object_min_width_m: float = Field(0.8, ge=0, description="class-independent ROI width prior (0: the "
                                      "segment's own extent only, which drops most far pedestrians' ROIs)")
    roi_min_px: int = Field(16, ge=1, description="smaller ROIs are dropped (laser-only sample)")
    roi_min_inside_share: float = Field(0.5, ge=0, le=1, description="ROIs with less of their unclipped area "
                                        "inside the image are dropped (laser-only sample): objects beside the "
                                        "field of view otherwise gave frame-sized crops (7 % of the ROIs of two "
                                        "held-out campus logs, 86 % right on clean data against 96 % elsewhere)")
    roi_size_px: int = Field(64, ge=16, description="ROIs are resized to this square before features")
    sift_words: int = Field(160, ge=1, description="visual vocabulary size (160 gives 943 features: 940 of the crop, 3 of its box)")
    vision_n_jobs: int = Field(2, ge=1)
    vision_denoise: bool = Field(False, description="blur ROIs whose colour noise is above vision_noise_threshold "
                                 "before the vision features (features/vision.py smooth_noisy). Off: it lowered "
                                 "Fig. 8's self-supervised accuracy on both held-out sets (100 %: 88.6 -> 87.1, "
                                 "85.2 -> 82.9 %)")
    vision_noise_threshold: float = Field(0.011, gt=0, description="colour noise level (half-resolution robust "
                                          "std) above which an ROI is smoothed")
    vision_noise_target: float = Field(0.01, gt=0, description="grey noise level the smoothing aims at")
    min_interval_s: float = Field(0.5, ge=0, description="a track is sampled at most this often")
    laser_sample_interval_s: float = Field(0.2, gt=0, description="sample rate without a camera")
    extent_statistic: str = Field("median", pattern="^(max|median)$",
                                  description="laser features max_along_extent / max_across_extent: the track's "
                                  "running median of its heading extents (segments of >= 2 returns) or running "
                                  "maximum (features/laser.py RunningExtents). Measured (reproduce plan, CV by "
                                  "track) max -> median: tuning pair campus 3201/3202 laser SVM UL 95.5 -> 97.0 %, "
                                  "combined 98.4 -> 98.8 %; held-out 3101/3102 93.1 -> 93.5 %, 95.5 -> 95.7 %. "
                                  "A saved laser model of the other statistic must be retrained")
    speed_estimator: str = Field("tracker", pattern="^(tracker|centroid|centroid_max)$",
                                 description="laser features speed / max_speed: the tracker's velocity norm and "
                                 "its running max (the paper's); or (centroid) the least-squares slope of the "
                                 "track's segment centroids over the last speed_window_s and its running max; or "
                                 "(centroid_max) the tracker's speed with that running max (features/laser_speed.py). "
                                 "Measured (session 16, fast CV by track) tracker -> centroid_max: tuning pairs "
                                 "3201/3202 ; 3401/3402 laser keys within noise (-0.1..+0.35), combined UL 98.98 -> "
                                 "98.75 ; 97.77 -> 97.88; held-out 3101/3102 laser SVM TL 95.11 -> 96.38, combined "
                                 "97.84 -> 97.76: kept off. centroid lowers the laser SVM on both tuning pairs")
    max_speed_hold_s: float = Field(0.5, ge=0,
                                    description="laser feature max_speed with the tracker's speed "
                                    "(speed_estimator tracker): the running max over the track's scans of its "
                                    "lowest speed over the last max_speed_hold_s (the highest speed it kept that "
                                    "long; features/laser_speed.py HeldSpeedMax); 0: the running max of the "
                                    "per-scan speed (the paper's). Session 17, with the laser feature occluded_frac added, fast CV by "
                                    "track, tuning pairs 3201/3202 ; 3401/3402, before -> after: laser SVM UL 97.05 -> "
                                    "97.96 ; 94.62 -> 95.56, TL 97.17 -> 97.89 ; 94.63 -> 95.21, LogitBoost UL 96.98 -> "
                                    "97.41 ; 94.44 -> 95.95, TL 97.18 -> 97.43 ; 95.38 -> 96.57, combined 98.69 -> 98.95 ; "
                                    "97.90 -> 98.17, general 98.14 -> 98.73 ; 97.43 -> 97.80; held-out 3101/3102 laser "
                                    "LogitBoost TL 95.28 -> 96.84, SVM TL 95.11 -> 97.35, combined 98.41 -> 98.90. A 1 s "
                                    "hold, a window of the last 9-37 observations instead, or a running 0.75-quantile "
                                    "measured within noise or lower (features/laser.py docstring)")
    speed_window_s: float = Field(2.0, gt=0, description="the centroid speed's window (s)")
    speed_consistency_tol_m: float | None = Field(0.15, ge=0, description="the centroid running max counts only "
                                                  "windows whose centroids fit one straight motion within this "
                                                  "RMS (m; None: every window)")


class OnlineConfig(_Section):
    """Online retraining (pipeline/online.py): retrain every N new persistent tracks or T s of log time."""

    enabled: bool = False
    every_n_tracks: int = Field(20, ge=1)
    every_s: float = Field(60.0, gt=0)
    min_tracks: int = Field(6, ge=1, description="persistent tracks with a stamp before the first training")
    window_s: float | None = Field(None, gt=0, description="train on the last window_s seconds of samples only")


class EvaluationConfig(_Section):
    """CLEAR MOT against ground-truth boxes (evaluation/metrics.py) and the CV of the classifiers."""

    match_threshold_m: float = Field(1.0, gt=0, description="largest hypothesis-to-box distance of a match")
    max_range_m: float | None = Field(30.0, gt=0, description="evaluate only within this range of base_link")
    fov_deg: float | None = Field(None, gt=0, le=360, description="evaluate only |bearing| <= fov/2")
    moving_speed_mps: float = Field(0.3, ge=0, description="an object is moving above this ground speed")
    n_folds: int = 5
    random_state: int = 0
    fold_groups: str = Field("track", pattern="^(track|object)$",
                             description="experiments' CV: folds keep each track whole (the paper's split) or "
                             "each ground-truth object (experiments/cv.py fold_groups; stricter: 212 of 451 "
                             "objects of campus 3101/3102 have several tracks). Measured, laser SVM UL / "
                             "combined UL, track -> object: 3201/3202 95.5 -> 95.6 / 98.4 -> 98.3 %, 3101/3102 "
                             "93.1 -> 93.2 / 95.5 -> 96.6 % with fold sd 2.3 -> 6.3 (the fold that holds all tracks "
                             "of 3101's fast motorbike, object 73, drops to 82 %). Kept 'track': the paper's split "
                             "and the comparable figure")


class TrackstampConfig(_Section):
    """The whole tree."""

    reader: ReaderConfig = ReaderConfig()
    sim: SimConfig = SimConfig()
    motion: MotionConfig = MotionConfig()
    segmentation: SegmentationConfig = SegmentationConfig()
    egomotion: EgomotionConfig = EgomotionConfig()
    tracker: TrackerConfig = TrackerConfig()
    persistency: PersistencyConfig = PersistencyConfig()
    stamp: StampConfig = StampConfig()
    clustering: ClusteringConfig = ClusteringConfig()
    classifier: ClassifierConfig = ClassifierConfig()
    samples: SamplesConfig = SamplesConfig()
    online: OnlineConfig = OnlineConfig()
    evaluation: EvaluationConfig = EvaluationConfig()

    def to_yaml(self) -> str:
        return yaml.safe_dump(self.model_dump(mode="json"), sort_keys=False)

    def updated(self, overrides: dict) -> TrackstampConfig:
        """A copy with nested ``overrides`` applied and validated; a bad value raises InputError
        naming the option (``section.option: what is wrong``)."""
        merged = _deep_merge(self.model_dump(mode="json"), overrides)
        try:
            return TrackstampConfig.model_validate(merged)
        except ValidationError as e:
            err = e.errors()[0]
            where = ".".join(str(x) for x in err["loc"])
            raise InputError(f"{where}: {err['msg']}") from None


def _deep_merge(base: dict, over: dict) -> dict:
    out = dict(base)
    for k, v in over.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = _deep_merge(out[k], v)
        else:
            out[k] = v
    return out


def load_config(path: Path | str | None) -> TrackstampConfig:
    """The default tree, updated from a YAML file if given. Bad files raise InputError."""
    if path is None:
        return TrackstampConfig()
    p = Path(path)
    if not p.is_file():
        raise InputError(f"{p}: config file not found")
    try:
        data = yaml.safe_load(p.read_text()) or {}
    except yaml.YAMLError as e:
        raise InputError(f"{p}: not valid YAML ({str(e).splitlines()[0]})") from None
    if not isinstance(data, dict):
        raise InputError(f"{p}: config must be a mapping of sections")
    try:
        return TrackstampConfig().updated(data)
    except InputError as e:
        raise InputError(f"{p}: {e}") from None
