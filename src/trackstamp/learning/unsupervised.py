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


def label_tracks(features: pd.DataFrame, profile: DesignProfile, *, n_components: int = 3,
                 random_state: int = 0, n_init: int = 3, init: str = "anchored",
                 prior_strength: float = 100.0, min_posterior: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """(labels (n,) object array of class names, posteriors (n, 3) in ``LABELS`` order).

    ``init``: "free" (the paper's EM: several k-means and random starts, the best
    likelihood kept, then components named by the prototypes), "prototypes" (``seeded_em``:
    one start at the profile's prototypes and class shares) or "anchored" (default; module doc; needs a
    profile with class covariances and ``n_components`` equal to its classes, else it falls
    back to "free" with a warning).
    ``features``: one row per persistent track with (at least) the profile's subset columns.
    ``min_posterior``: a track whose largest class posterior is below it is left unlabelled
    (label None, its posteriors kept): too little evidence for a training label (0: label all,
    the paper's choice). Rows with a missing or non-finite value get label None and NaN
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
            gm = AnchoredGaussianMixture(profile.prototype_matrix(), profile.covariance_array(), w,
                                         prior_strength=prior_strength, covariates=cov).fit(z[ok])
            resp = gm.predict_proba(z[ok])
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
