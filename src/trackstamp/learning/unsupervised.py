"""Unsupervised track labels (paper §4.4): EM on the profile's stamp-feature subset.

The persistent tracks of a log are scaled with the design profile's scaler and clustered by a
full-covariance Gaussian mixture (``fit_em``, several starts). Each component is named after a
class by matching component means to the profile's class prototypes (Hungarian algorithm on
squared distances in the scaled space), so that three clusters get three different names.
When a log lacks some class (a road with cars only), one-to-one matching would force a wrong
name on a component that sits far from its matched prototype; a component whose matched
prototype is more than ``RENAME_RATIO`` times farther than its nearest prototype therefore
takes the nearest one's name instead (components may then share a name). A track's class
posterior is the sum of its component responsibilities per name.

With ``init="anchored"`` (the default of the config) the mixture is instead an
``AnchoredGaussianMixture``: MAP EM whose component k has a prior at the profile's class k
(prototype mean and class covariance, worth ``prior_strength`` tracks), so component k keeps
standing for class k and no naming step is needed. Measured on the design scenario, leave one
log out (the profile learned on two logs, labels made on the third, all its persistent tracks
clustered): free EM + naming 65 %, EM started at the prototypes 71-81 %, anchored (strength
100) 84-87 %; free EM on a log with ~40 % of its persistent tracks on parked cars and clutter
spends components on those and on splitting pedestrians, and loses the bikes.

What limits the labels is the features more than the mixture (measured on held-out campus
logs, seeds 3001/3002, 579 moving persistent tracks): with the paper's 9 features 42 of 299 cars
were labelled bike and 28 pedestrian, 29 of 51 bikes missed; those cars were end-on (their rear
in view, the 1.7-2.5 m line a bike seen obliquely also makes) and far (25-40 m, 4-5 returns),
and a supervised classifier trained on the design tracks' true labels reached only 83 % on
the same 9 features. The profile's subset may therefore use the motion-frame extents
(``stamps.features.motion_extents``, ``ALL_FEATURE_NAMES``): 79 -> 91 % on those logs.

The profile's subset may end with covariates (``DesignProfile.covariate_features``: the median
range, ``stamps.features.track_range``): the anchored mixture conditions each class Gaussian on
them (``AnchoredGaussianMixture`` ``covariates``) instead of using them as evidence, so the
extents and cell counts of a far, sparse track are compared with what that class shows at that
range. The free and prototype-started mixtures cannot condition and cluster without them.
Measured on persistent tracks of moving objects (features recorded with the session-4 front
end before its last tracker change, relabelled with each profile), the previous default
profile -> the shipped one (``tools/make_default_profile.py``: transfer search and
one-standard-error rule on five design logs, the covariate appended): fresh campus seeds
5101-5105 (240 s, 536 tracks) 93.5 -> 94.6 %, campus 3001/3002 (the reproduce logs, streamed
laser-only, 474 tracks) 94.9 -> 96.6 %. Tried and not kept (no gain on held-out logs): other
speed estimates (whole-track line fits, medians of local speeds), extents from segments with at least 3 or 5 returns or from higher quantiles, the
number of returns as a feature or covariate, class prototypes from pure tracks only, several
Gaussians per class, and M-step weights growing with a track's returns.

Session 5, logs streamed with that session's working tree, the same shipped profile: fresh campus
seeds 5201-5210 (240 s each, 1040 tracks) 95.9 % (92.2-99.0 per log; with
min_posterior 0.9: 98.0 % of the 94.8 % labelled); the reproduce logs 3001/3002 labelled
log by log 96.1 % (463 / 482). A broad background component in the anchored EM (a fixed
Gaussian over all tracks with 4-16 times their covariance and a learned weight, to absorb
clutter and impure tracks) changed one track in 638: not kept. Of the remaining errors about
half are impure tracks (the majority object holds under 60 % of the track), the rest slow or
far cars (2-3 returns at 20-40 m) called pedestrian and a few end-on cars called bike.

``min_posterior`` leaves the tracks with too little evidence unlabelled instead. On the same
held-out logs with the shipped profile, threshold 0.9: 5101-5105 96.8 % right of the 94.6 % of
tracks labelled, 3001/3002 97.4 % of 95.6 %. It did not help the classifiers trained from the
labels (reproduce CV, seeds 3001/3002, without -> with it: combined 95.2 -> 95.1 % with
LogitBoost fused, 95.9 -> 95.7 % with the vision SVM), so the default is 0: every track labelled.

Session 9 (issue 7: on campus 3101 one motorbike's 1054-scan track, seen end-on, across 0.47 m,
along 0.79 m, is labelled car with posterior 0.74 and teaches the classifiers that it is a car).
Measured on the tuning pair campus 3201/3202 (reproduce plan, CV by track; laser SVM UL /
combined UL, %): defaults 95.5 / 98.4; min_posterior 0.7 95.4 / 98.3, 0.8 95.6 / 98.4, 0.9
95.7 / 98.4; prior_strength 30 95.1 / 98.4, 300 95.5 / 98.4: nothing to keep. As a diagnostic
only (not a choice), min_posterior 0.8 on 3101/3102 halves the combined bikes called car (18 -> 9 %)
but sends them to pedestrian instead (bike recall 74 -> 70 %; laser SVM 93.5 -> 93.4 %).

Session 10 (issue 7 again, current front end and profile {across, along} + median range). On
3101/3102 the classifiers' bikes called car (13 %) are one track: the motorbike's 2001-scan track,
called car in the test fold where its 1054-scan sibling (end-on: across 0.47 m, along 0.79 m, 18 m)
is a training track and the labeller calls it car (posterior 0.50 car / 0.47 bike; bike in the
other folds at 0.50-0.56). That track lies outside every design class: the design set's 74 bike
tracks hold 15 motorbikes (across 0.33 +- 0.08 m, along 1.41 +- 0.39 m: seen passing, none end-on
and long), 59 bicycles (across 0.17 m); the car class (across 1.5 +- 0.5 m) is the broadest, and
EM on the log widens it further (the fitted car sd of log(1 + across) 0.24 -> 0.28) until it
takes the outlier. The design preset was not changed: its motorbike share of bike frames
(ground truth, 15 %) is campus's (3201/3202 13 %, 3102 15 %); 3101's 67 % is that one motorbike
following the ego for minutes. The anchor was too loose instead: ``prior_strength`` 100 was
measured on design logs of ~225 tracks, while the CV labels ~510 at once (two logs' training
folds), where the same 100 tracks weigh half as much. ``prior_share`` (config default 0.45, what
100 is on a design log; at least ``prior_strength``) keeps that balance. Labels pooled over the
5 CV folds (tuning pair 3201/3202 / held-out 3101/3102, %): fixed strength 10 92.9 / 91.9, 30
93.8 / 94.2, 50 94.0 / 94.9, 100 94.5 / 96.9, 200 94.9 / 96.9, 500 95.1 / 97.1, 1000 95.3 /
96.9, 1e5 (the prior alone: the end-on motorbike goes to pedestrian, bike samples labelled bike
64 %) 95.3 / 96.8; share 0.3 94.8 / 97.0, 0.45 95.0 / 97.0, 0.6 95.0 / 97.1, 1.0 95.1 / 97.0.
Reproduce plan, CV by track, share off -> 0.45: 3201/3202 laser SVM UL 96.4 -> 96.8, vision
LogitBoost UL 95.9 -> 95.2, combined 98.9 -> 99.0, general 98.3 -> 98.4, no speed 96.8 -> 96.9;
3101/3102 laser SVM 94.0 -> 94.4, vision 94.4 -> 95.6, combined 96.0 -> 97.3, general 94.5 -> 95.7,
no speed 92.3 -> 93.9, combined bikes called car 13 -> 0 % (recall 79 -> 92 %); fresh campus
3401/3402 (600 s, motorbikes 25-30 % of bike frames) labels 94.3 -> 94.2, laser SVM 94.4 -> 94.4,
combined 97.6 -> 97.6, general 97.1 -> 97.2, no speed 96.2 -> 96.2; 3301/3302 (300 s: ~220 tracks
per fold, the floor of 100 holds) identical. Fig. 6 does not use these labels. The end-on track
stays a marginal bike (posterior 0.44-0.49, the rest mostly car): a bike class of two Gaussians
(bicycle, motorbike) would model it better; not tried here.

Session 14 (LABELS, issue 5/7: with session 12's motion detector and speed the labels of 3101/3102
fell 96.7 -> 95.6 %). Diagnosis, CV folds' training labels pooled (each track labelled in 4 folds),
session-11 -> session-13 tracks, same profile: labelled tracks 596 -> 617, wrong fold labels 79 ->
108 (3.3 -> 4.4 %), tracks wrong 20 -> 28. The rise is impure tracks (purity < 0.8: 83 -> 105,
wrong 5 -> 12; pure tracks wrong 15 -> 16): pedestrian tracks holding a second walker abreast
(across 0.74-1.17 m: car) or background (along 1.2-3.2 m: bike or car), a bike and a car track
merged with other returns; pedestrians' wrong fold labels 16 -> 34, all on impure tracks. The
stable rest: far bikes (28-40 m, 2-9 cells, 4-5 m/s) called pedestrian, far or end-on cars called
pedestrian, short car tracks (13-16 scans). The tuning pairs show the same kinds (3201/3202: 148
wrong of 2560, half beyond 30 m; far bikes at 3.7-5.5 m/s called pedestrian the largest group).
Tried: the anchored EM fitted only on tracks of true purity >= 0.8 (an oracle for any purity
proxy; all tracks still labelled from the fit): 3201/3202 95.31 -> 95.20, 3401/3402 96.49 -> 96.40
(profile with speed): impure tracks do not spoil the fit, they are mislabelled themselves; no proxy
was built. ``prior_share`` 0.3 / 0.7 / 1.0 and ``prior_strength`` 200: within 0.1. The bike
class's along-extent sd x 1.5 / 2 / 3 (for end-on bikes; shipped subset with speed): 95.3 -> 94.7 /
93.7 / 93.4 and 96.6 -> 95.9 / 94.5 / 94.2 (bikes found, more cars and walkers called bike). The design
tool rerun on the current front end (``tools/make_default_profile.py``, design seeds 0-4, 8 min;
1104 labelled tracks) picks {min_asp_ratio, max_asp_ratio, max_speed, across, along} + range:
labels 94.2 -> 94.7 / 95.5 -> 96.1 on the tuning pairs, but on 3101/3102 combined 97.4 -> 97.0
(its bike class is narrower across, 0.07 vs 0.10 in log(1 + m), and the end-on motorbike's
1083-scan track becomes car: bike samples labelled car 0.9 -> 12 %); not shipped. Its design
pedestrians' max speed is also tighter (the consistent-span speed), so pedestrians with residual
speed spikes become bikes. Shipped instead: the previous profile restricted to {max_speed, across,
along} + range from its own design statistics (``profile.restrict_profile``). CV by track, labels /
laser SVM UL / combined UL / general, %: 3201/3202 94.22 / 97.05 / 98.76 / 98.24 -> 95.31 / 97.13
/ 98.90 / 98.30; 3401/3402 95.52 / 94.54 / 97.63 / 97.11 -> 96.58 / 94.68 / 97.59 / 97.14;
3101/3102 95.62 / 94.20 / 97.38 / 96.11 -> 96.31 / 94.45 / 97.35 / 96.08 (combined and general
within one test sample). The remaining errors: far bikes seen end-on (along 0.2-0.4 m at 30-40 m,
design bikes 0.9 m there: the design scenario sees bikes passing) and the impure tracks.

Session 15 (LABEL3, issue 7: on 3101/3102 the laser SVM on these labels was 94.4 %, below the paper,
and Fig. 8 at 100 % corrupted 89.7 %, below 90). A far bike seen end-on gives one or two returns a
scan: its along extent (0.2-0.3 m) is not its length, and the anchored EM called it pedestrian at
4-5 m/s; a bike ahead of the ego shows only its rear (along 0.02-0.05 m). The tracks carry three
viewing-quality features (``stamps.features.view_features``: median returns per segment, end-on
cosine, time span), and the EM leaves out of a track's evidence what its view cannot show
(``hidden_cells``, ``AnchoredGaussianMixture`` ``hidden``; config ``clustering.hide_*``): the along
extent of a track seen end-on (cos >= 0.9) with at most 2 returns a scan or at most 0.1 m along its
motion, and the max speed of a track spanning under 1 s (a whole-span mean over a few centroid
jumps); such a track is classified on its other features, and the class Gaussians are learned from
the tracks that show all. The design profile is unchanged. Fast CV by track (folds of
``experiments.cv``, random_state 0), off -> on, labels / laser SVM UL / combined UL / Fig. 8
self-supervised at 100 % (LogitBoost), %: 3201/3202 95.31 / 97.13 / 98.90 / 92.34 -> 96.21 / 97.21 /
98.98 / 92.00 (bikes called pedestrian 40 -> 20 of 2560 fold labels); 3401/3402 96.58 / 94.68 /
97.63 / 91.17 -> 97.37 / 94.75 / 97.77 / 90.69 (20 -> 8 of 2280; training ROI samples wrongly labelled
2.5 -> 1.9 %); held out 3101/3102 96.31 / 94.45 / 97.35 / 89.70 -> 96.84 / 94.80 / 97.84 / 90.14 (laser
SVM on true labels 95.11, Fig. 8 90.78). The laser SVM is at its true-label figure on the tuning pairs
(97.17, 94.63) and Fig. 8 moves within one fold sd (1.1-1.8) on all three. Tried (fold labels
3201/3202 / 3401/3402): along hidden for every end-on track 94.65 / 95.31, for one-return tracks
whatever the view 95.90 / 95.61, both extents of one-return tracks 94.69 (3201); only the short
tracks' speed 95.31 / 96.36; proxies of the returns from the 12 features (max_num_cells <= 5-10,
min_num_cells <= 2-3) 94.26-95.47 (3201); the missing-data EM's M-step (hidden cells completed)
96.21 / 97.02 and the plain M-step 95.90 / 97.06 (``AnchoredGaussianMixture``); the median or 0.75
quantile of the span speeds instead of max_speed (``stamps.speed``; max_speed's design statistics)
95.12 / 96.67 and 95.31 / 96.67.

Session 16 (LABEL4, issue 7: the remaining errors). Fold labels of the tuning pairs 3201/3202 /
3401/3402 (97 of 2560 / 60 of 2280 wrong), grouped: cars called pedestrian 20 / 24 (far, 25-43 m,
end-on, 2-3 returns, across 0.2-0.55 m: a car's rear half hidden behind a parked car), cars called bike
24 / 12 (a car's side 0.7-2.2 m long seen between obstacles at 23-40 m, or near and crossing), bikes
called pedestrian 20 / 8 (far bikes, 1 return a scan, really slow in the ground truth: 0.1-1.4 m/s;
two near bikes ahead at 2.2 m/s), walkers called car or bike 33 / 16 (impure tracks: purity
0.1-0.56). The first two are one cause: the object is seen only in part, and its extents are lower
bounds. Of those 20 cars (11 / 9 tracks) 17 have ``occluded_frac`` >= 0.9 (median 1.0;
``stamps.features.occluded_edges``: the beam beside a segment's end hits something nearer, or the end
is the field of view's); far (> 20 m) end-on walkers have 0.15-0.17 in the median, 0.5-0.55 at the 90th
percentile, and 0.7 % of all walker tracks and 2-3 % of bike tracks reach 0.9 (cars 12-17 %). ``censored_cells`` takes both extents of a track with ``occluded_frac`` >= 0.9 as
lower bounds (``AnchoredGaussianMixture`` ``censored``: the class's conditional survival P(x' >= x)
instead of its density). Fast CV (``experiments.cv``, 5 folds by track, random_state 0), off -> on,
labels / laser SVM UL / combined UL / Fig. 8 self-supervised at 100 %: 3201/3202 96.21 / 97.21 / 98.98
/ 92.00 -> 97.27 / 97.05 / 98.69 / 92.59 (cars called pedestrian 20 -> 6, called bike 24 -> 4; 2 far
bikes, 16 and 21 scans, become car); 3401/3402 97.37 / 94.75 / 97.77 / 90.69 -> 98.64 / 94.62 / 97.90 /
91.00 (cars called pedestrian 24 -> 8, bike 12 -> 0). The labels gain on every fold of both pairs
(0.8-1.5 points, fold sd 0.2-0.6); the other figures move within one fold sd. Tried on the fold labels
(3201 / 3401): the beam two or three beside the edge as well, 96.91 / 98.46 and 96.64 / 97.76; the
threshold 0.8 / 0.99 97.38 / 98.29 and 96.99 / 98.29; the across extent alone censored 97.19 / 98.46;
margins 0.1-1.0 m for "nearer" the same; threshold 0.5 (two beams) 95.47 / 94.30; hiding the extents
instead of censoring them (at 0.9) 95.94 / 94.96, the across extent alone 95.51 / 96.01. Adding one
of the paper's 9 features to the subset (``restrict_profile``): 95.31-96.72 / 96.40-97.19. Left: the slow far bikes (nothing in a 1-return track tells a bike at 0.6 m/s from a
walker) and the impure tracks.

Session 19 (LABW, issue 4: can the labeller absorb ``tracker.centre_inherit``'s label cost by weighing
short or impure tracks down?). TRKQ8's laser-only screen (each log streamed without the camera, EM
labels of all stamped tracks of the pair against the truth, as this function makes them), session 18's
code (74ae27a) -> centre_inherit with the session-18 heir rules (centre 0.4, explained 0.3, max_cos 0.7,
walkers, 1.5 s), % (stamped tracks, wrong): 3201/3202 tracker seed 0 97.55 (683, 16) -> 97.20 (742,
20), seed 1 97.07 (679, 19) -> 96.92 (743, 22); 3401/3402 seed 0 96.42 (614, 21) -> 96.04 (655, 25),
seed 1 97.38 (595, 15) -> 97.10 (647, 18), seed 2 97.92 (602, 12) -> 96.99 (654, 19): lower at all 5
pair-seeds, mean -0.42 (TRKQ8's tree before the session-18 merge: 98.05 -> 97.08, 97.67 -> 97.81). The
heir candidates and inherited heirs are labelled right (0-2 wrong of 50-80) and do not move the fit:
labelling the other tracks alone flips 0-2 of them. The extra errors are other tracks, mostly impure:
of the tracks sharing their true object with a centre- or pair-born track within 2 s, 7.6 % are wrong
(24 of 315; the 5 pair-seeds above with centre_inherit), of the rest 2.5 % (without centre_inherit 2.7 % of all). Duration
is no impurity proxy here (AUC of span_s, n_scans for purity < 0.65: 0.48, 0.44); occluded_frac a weak
one (0.78 among walkers). Tried, each a per-track evidence weight e in (0, 1] (the anchored EM's class
densities raised to e, the M-step weighted by e): e = min(1, span_s / 1 or 2 s), min(1, median_returns
/ 3), both, 1 - 0.5 or 0.8 occluded_frac (also in the E-step or the M-step alone): the wrong tracks
moved by -2 to +5 (of 11-20 a set; mean over 8 sets 97.53 -> 97.47-97.57); e = 0.5 or 0.2 for a track
that is the parent of an heir candidate (its record's parent_id): no change (22, 25 wrong); the parent
taking its longest child's label: -1 / -1 / +2. Not kept: what the labeller sees (max speed and
extents) cannot tell these impure walker tracks (a walker merged with scenery or a neighbour, 0.6-1 m
across or 1-5 m along at walking speed) from the slow cars beside them (of the tracks wider than 0.55 m
or longer than 1 m and slower than 1.6 m/s, 61 are cars, 13 walkers). The cost is the tracker's: its
centre births leave the track that shared the walker impure.

Session 19 (lead), ``min_posterior`` 0.9 for Fig. 8 (at 100 % corrupted the self-supervised vision
LogitBoost reads 1.0 / 0.4 points under its retraining on true labels on the tuning pairs, so the
labels might matter there): fast CV by track, 5 folds, 3201/3202 | 3401/3402, 0 -> 0.9: Fig. 8
self-supervised at 100 % 91.99 -> 91.53 | 91.61 -> 90.34, clean 97.39 -> 97.66 | 96.88 -> 96.89,
combined UL 98.89 -> 98.96 | 98.17 -> 98.11: dropping the unsure tracks' samples costs more than
their labels' errors where the features are weak. Not kept.
"""

from __future__ import annotations

import logging
import warnings

import numpy as np
import pandas as pd
from scipy.optimize import linear_sum_assignment
from sklearn.exceptions import ConvergenceWarning
from sklearn.mixture import GaussianMixture
from threadpoolctl import threadpool_limits

from trackstamp.errors import InputError
from trackstamp.learning.clustering import AnchoredGaussianMixture, fit_em
from trackstamp.learning.profile import DesignProfile
from trackstamp.records import LABELS
from trackstamp.stamps.features import VIEW_FEATURE_NAMES

log = logging.getLogger(__name__)

#: distance ratio (matched / nearest prototype) above which a component takes the nearest name
RENAME_RATIO = 2.0


def name_components(means: np.ndarray, profile: DesignProfile, columns: list[int] | None = None) -> list[str]:
    """A class name for each (C, k) component mean in the profile's scaled subset space
    (restricted to ``columns`` of it when given)."""
    protos = profile.prototype_matrix()
    if columns is not None:
        protos = protos[:, columns]
    names = profile.labels
    d2 = ((means[:, None, :] - protos[None, :, :]) ** 2).sum(axis=2)  # (C, P)
    rows, cols = linear_sum_assignment(d2)
    out = [names[int(np.argmin(d2[c]))] for c in range(means.shape[0])]  # default: nearest
    for r, c in zip(rows, cols, strict=True):
        nearest = float(d2[r].min())
        if np.sqrt(d2[r, c]) <= RENAME_RATIO * np.sqrt(nearest) + 1e-12:
            out[r] = names[c]
    return out


def seeded_em(z: np.ndarray, profile: DesignProfile, random_state: int = 0,
              columns: list[int] | None = None) -> GaussianMixture:
    """EM started from the profile: one component per profile class, its mean at the class
    prototype, its weight the class's share of the design set (a class absent from
    ``class_fractions`` gets an equal share). Component k then stands for ``profile.labels[k]``.

    Why: a free EM start with a rare class (bikes, 4-10 % of tracks) often spends a component
    on splitting a frequent class; the prototypes are what names clusters anyway.
    ``columns``: the columns of the subset space that ``z`` holds (default all).
    """
    protos = profile.prototype_matrix()
    if columns is not None:
        protos = protos[:, columns]
    w = np.array([profile.class_fractions.get(c, 0.0) for c in profile.labels], dtype=np.float64)
    w = np.where(w > 0, w, 1.0 / len(w))
    w = np.clip(w, 0.02, None)
    w /= w.sum()
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", category=ConvergenceWarning)
        return GaussianMixture(n_components=protos.shape[0], covariance_type="full", means_init=protos,
                               weights_init=w, reg_covar=1e-4, max_iter=200,
                               random_state=random_state).fit(z)


def hidden_cells(features: pd.DataFrame, profile: DesignProfile, *, hide_along_max_returns: float | None = None,
                 hide_along_min_cos: float = 0.9, hide_along_max_m: float | None = None,
                 hide_speed_max_span_s: float | None = None) -> np.ndarray:
    """(n, k) bool: the cells of ``profile.transform(features)`` a track cannot show, for the
    anchored EM's ``hidden`` (module doc, session 15). ``along_extent`` is hidden for a track seen
    end-on (``end_on_cos >= hide_along_min_cos``) with few returns (``median_returns <=
    hide_along_max_returns``: one or two returns a scan measure no length) or with an extent along
    its motion of at most ``hide_along_max_m`` (the depth of the rear in view, not the object's
    length); ``max_speed`` for a track whose segments span less than ``hide_speed_max_span_s``
    seconds (``span_s < hide_speed_max_span_s``: a whole-span mean, not a speed); None: that rule off.
    Needs the viewing-quality columns ``median_returns``, ``end_on_cos``, ``span_s``; without them, or
    when the profile's subset lacks the feature, nothing is hidden. A row keeps at least one
    non-covariate feature (the rules never hide all of them)."""
    k = len(profile.feature_subset)
    hid = np.zeros((len(features), k), dtype=bool)
    if not set(_HIDE_COLUMNS) <= set(features.columns):
        return hid
    cols = {n: features[n].to_numpy(dtype=np.float64) for n in _HIDE_COLUMNS}
    with np.errstate(invalid="ignore"):  # NaN end_on_cos (never moving): not end-on
        rules = []
        end_on = cols["end_on_cos"] >= hide_along_min_cos
        if hide_along_max_returns is not None:
            rules.append(("along_extent", end_on & (cols["median_returns"] <= hide_along_max_returns)))
        if hide_along_max_m is not None and "along_extent" in features.columns:
            rules.append(("along_extent", end_on & (features["along_extent"].to_numpy(dtype=np.float64)
                                                    <= hide_along_max_m)))
        if hide_speed_max_span_s is not None:
            rules.append(("max_speed", cols["span_s"] < hide_speed_max_span_s))
    feat = [j for j in range(k) if j not in profile.covariate_indices]
    for name, rows in rules:
        if name in profile.feature_subset and profile.feature_subset.index(name) in feat:
            hid[rows, profile.feature_subset.index(name)] = True
    if feat:
        hid[hid[:, feat].all(axis=1)] = False
    return hid


_HIDE_COLUMNS: tuple[str, ...] = VIEW_FEATURE_NAMES[:3]
"""The viewing-quality columns ``hidden_cells`` reads (``median_returns``, ``end_on_cos``, ``span_s``)."""

CENSORED_FEATURES: tuple[str, ...] = ("across_extent", "along_extent")
"""The features ``censored_cells`` may take as lower bounds: the visible extents."""


def censored_cells(features: pd.DataFrame, profile: DesignProfile, *,
                   censor_extents_min_occluded: float | None = None) -> np.ndarray:
    """(n, k) bool: the cells of ``profile.transform(features)`` that are lower bounds, for the
    anchored EM's ``censored`` (module doc, session 16): both visible extents (``CENSORED_FEATURES``
    in the profile's subset) of a track with ``occluded_frac >= censor_extents_min_occluded`` (that
    share of its segments or more have an occluded edge, ``stamps.features.occluded_edges``: the
    object is at least as wide and long as it looked). None, no ``occluded_frac`` column, or NaN in
    it (a front end that records no flags): nothing censored."""
    k = len(profile.feature_subset)
    cen = np.zeros((len(features), k), dtype=bool)
    if censor_extents_min_occluded is None or "occluded_frac" not in features.columns:
        return cen
    occ = features["occluded_frac"].to_numpy(dtype=np.float64)
    with np.errstate(invalid="ignore"):  # NaN: no flags recorded, nothing censored
        rows = occ >= censor_extents_min_occluded
    for name in CENSORED_FEATURES:
        j = profile.feature_subset.index(name) if name in profile.feature_subset else -1
        if j >= 0 and j not in profile.covariate_indices:
            cen[rows, j] = True
    return cen


def label_tracks(features: pd.DataFrame, profile: DesignProfile, *, n_components: int = 3,
                 random_state: int = 0, n_init: int = 3, init: str = "anchored",
                 prior_strength: float = 100.0, min_posterior: float = 0.0,
                 prior_share: float | None = None, hide_along_max_returns: float | None = None,
                 hide_along_min_cos: float = 0.9, hide_along_max_m: float | None = None,
                 hide_speed_max_span_s: float | None = None,
                 censor_extents_min_occluded: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(labels (n,) object array of class names, posteriors (n, 3) in ``LABELS`` order).

    ``init``: "free" (the paper's EM: several k-means and random starts, the best
    likelihood kept, then components named by the prototypes), "prototypes" (``seeded_em``:
    one start at the profile's prototypes and class shares) or "anchored" (default; module doc; needs a
    profile with class covariances and ``n_components`` equal to its classes, else it falls
    back to "free" with a warning).
    ``features``: one row per persistent track with (at least) the profile's subset columns.
    ``prior_share``: with "anchored", the prior is worth ``max(prior_strength, prior_share * n)``
    tracks per component, n the tracks clustered (None: ``prior_strength``; module doc).
    ``min_posterior``: a track whose largest class posterior is below it is left unlabelled
    (label None, its posteriors kept): too little evidence for a training label (0: label all,
    the paper's choice). ``hide_*``: with "anchored", features a track cannot show left out of its
    evidence (``hidden_cells``; the features need the ``VIEW_FEATURE_NAMES`` columns; None: off).
    ``censor_extents_min_occluded``: with "anchored", the extents of a track with at least this
    ``occluded_frac`` are taken as lower bounds (``censored_cells``; None: off).
    Rows with a missing or non-finite value get label None and NaN
    posteriors. Raises
    InputError when fewer tracks than ``n_components`` have finite features (nothing to
    cluster into that many groups), naming how many there are.
    """
    z = profile.transform(features)
    ok = np.all(np.isfinite(z), axis=1)
    n_ok = int(ok.sum())
    if n_ok < n_components:
        raise InputError(f"{n_ok} persistent tracks with stamp features; at least "
                         f"{n_components} are needed to cluster them into {n_components} groups")
    if init not in ("prototypes", "free", "anchored"):
        raise ValueError(f"label_tracks: init must be 'free', 'prototypes' or 'anchored', got {init!r}")
    if prior_share is not None and not prior_share >= 0.0:
        raise ValueError(f"label_tracks: prior_share must be >= 0 or None, got {prior_share}")
    if not 0.0 <= min_posterior <= 1.0:
        raise ValueError(f"label_tracks: min_posterior must be in [0, 1], got {min_posterior}")
    if init == "anchored" and not (profile.has_class_covariances and len(profile.labels) == n_components):
        log.warning("the design profile has no class covariances for %d classes: free EM instead of "
                    "the anchored mixture", n_components)
        init = "free"
    seeded = init == "prototypes" and len(profile.labels) == n_components
    cov = profile.covariate_indices
    with threadpool_limits(1):
        if init == "anchored":
            w = np.array([max(profile.class_fractions.get(c, 0.0), 0.02) for c in profile.labels])
            tau = prior_strength if prior_share is None else max(prior_strength, float(prior_share) * n_ok)
            hid = hidden_cells(features, profile, hide_along_max_returns=hide_along_max_returns,
                               hide_along_min_cos=hide_along_min_cos, hide_along_max_m=hide_along_max_m,
                               hide_speed_max_span_s=hide_speed_max_span_s)[ok]
            cen = censored_cells(features, profile, censor_extents_min_occluded=censor_extents_min_occluded)[ok] & ~hid
            hid = hid if hid.any() else None
            cen = cen if cen.any() else None
            gm = AnchoredGaussianMixture(profile.prototype_matrix(), profile.covariance_array(), w,
                                         prior_strength=tau, covariates=cov).fit(z[ok], hidden=hid, censored=cen)
            resp = gm.predict_proba(z[ok], hidden=hid, censored=cen)
        else:
            # a plain mixture cannot condition on covariates: it clusters the other features
            feat = [j for j in range(z.shape[1]) if j not in cov]
            zf = z[ok][:, feat]
            gm = (seeded_em(zf, profile, random_state, columns=feat) if seeded
                  else fit_em(zf, n_components, random_state, n_init=n_init))
            resp = gm.predict_proba(zf)
    names = (list(profile.labels) if init == "anchored" else name_components(gm.means_, profile, columns=feat))
    post = np.full((z.shape[0], len(LABELS)), np.nan)
    p_ok = np.zeros((n_ok, len(LABELS)))
    for c, name in enumerate(names):
        p_ok[:, LABELS.index(name)] += resp[:, c]
    post[ok] = p_ok
    labels = np.full(z.shape[0], None, dtype=object)
    labels[ok] = np.array(LABELS, dtype=object)[np.argmax(p_ok, axis=1)]
    unsure = np.flatnonzero(ok)[p_ok.max(axis=1) < min_posterior]
    labels[unsure] = None
    if unsure.size:
        log.info("%d of %d tracks left unlabelled (largest posterior < %.2f)", unsure.size, n_ok, min_posterior)
    log.debug("EM components named %s; counts %s", names,
              {c: int(np.sum(labels[ok] == c)) for c in LABELS})
    return labels, post
