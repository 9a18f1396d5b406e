"""Forced features and covariates of the design search (issue 7: a speed-free labelling subset
calls a fast bike seen end-on a pedestrian): a forced feature is in every searched subset and
the subset count is 2**m; the covariates named replace the default ones and condition the
anchored fit; on a sampled model whose design logs see every bike passing (long along the
heading) but whose new log sees half of them end-on, the subset the rule picks without speed
loses those bikes to pedestrian, and forcing max_speed into the search recovers them."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from trackstamp.learning.profile import learn_profile
from trackstamp.learning.selection import transfer_search
from trackstamp.learning.unsupervised import label_tracks

A = np.array([[0.99, 0.01], [0.02, 0.98]])
NAMES = ("max_asp_ratio", "max_speed", "across_extent", "along_extent")

#: per class: (mean, sd) of max_speed (m/s), across, along (m); bikes' along when end-on
MODEL = {"bike": ((5.0, 0.8), (0.25, 0.05), (1.6, 0.15)),
         "pedestrian": ((1.4, 0.25), (0.40, 0.06), (0.40, 0.06)),
         "car": ((6.0, 1.5), (1.8, 0.2), (4.2, 0.4))}
END_ON_ALONG = (0.35, 0.06)


def _tracks(counts: dict[str, int], seed: int, end_on_share: float = 0.0) -> tuple[pd.DataFrame, np.ndarray]:
    rng = np.random.default_rng(seed)
    rows, y = [], []
    for c, n in counts.items():
        (sm, ss), (am, asd), (lm, lsd) = MODEL[c]
        for i in range(n):
            end_on = c == "bike" and i < end_on_share * n
            along = rng.normal(*END_ON_ALONG) if end_on else rng.normal(lm, lsd)
            rows.append({"max_asp_ratio": rng.uniform(0.1, 0.9), "max_speed": max(rng.normal(sm, ss), 0.05),
                         "across_extent": max(rng.normal(am, asd), 0.02), "along_extent": max(along, 0.02),
                         "median_range": rng.uniform(5.0, 30.0)})
            y.append(c)
    return pd.DataFrame(rows), np.array(y, dtype=object)


def _design(seed: int = 3):
    parts = [_tracks({"bike": 15, "pedestrian": 60, "car": 45}, seed + g) for g in range(3)]
    f = pd.concat([p[0] for p in parts], ignore_index=True)
    y = np.concatenate([p[1] for p in parts])
    g = np.concatenate([np.full(len(p[1]), i) for i, p in enumerate(parts)])
    return f, y, g


def test_forced_feature_is_in_every_subset_and_the_count_is_2_to_the_m() -> None:
    f, y, g = _design()
    names = NAMES + ("median_range",)
    plain = transfer_search(f, y, g, names=names, log_features=(), n_jobs=1)
    forced = transfer_search(f, y, g, names=names, log_features=(), n_jobs=1, forced=("max_speed",))
    assert len(plain) == 2 ** 4 - 1 and len(forced) == 2 ** 3
    assert all("max_speed" in s for s in forced["subset"]) and forced["subset"].iloc[0] == ("max_speed",)
    assert len(set(forced["subset"])) == len(forced) and all("median_range" not in s for s in forced["subset"])
    assert set(forced["covariates"]) == {("median_range",)}
    # each forced subset scores as the same subset of the plain search (the folds are the same)
    a = plain.set_index("subset")
    for _, r in forced.iterrows():
        assert r["balanced_accuracy"] == pytest.approx(a.loc[[r["subset"]], "balanced_accuracy"].iloc[0])
    with pytest.raises(ValueError, match="forced"):
        transfer_search(f, y, g, names=names, log_features=(), n_jobs=1, forced=("median_range",))
    with pytest.raises(ValueError, match="forced"):
        transfer_search(f, y, g, names=names, log_features=(), n_jobs=1, forced=("min_compact",))


def test_named_covariates_condition_the_anchored_fit() -> None:
    """Extents that shrink with range: alone they overlap between classes, conditioned on the
    range (a covariate) they separate; the covariates named replace the default median range."""
    rng = np.random.default_rng(5)
    n = {"bike": 60, "pedestrian": 90, "car": 90}
    base = {"bike": 0.6, "pedestrian": 0.9, "car": 1.2}
    rows, y = [], []
    for c, k in n.items():
        r = rng.uniform(5.0, 40.0, k)
        rows.append(pd.DataFrame({"across_extent": base[c] * (1.6 - r / 40.0) + rng.normal(0, 0.03, k),
                                  "median_range": r, "max_speed": rng.uniform(0.5, 3.0, k)}))
        y += [c] * k
    f = pd.concat(rows, ignore_index=True)
    y = np.array(y, dtype=object)
    g = np.arange(len(y)) % 3
    names = ("across_extent", "median_range")
    cond = transfer_search(f, y, g, names=names, log_features=(), n_jobs=1)
    free = transfer_search(f, y, g, names=names, log_features=(), n_jobs=1, covariates=())
    assert list(cond["subset"]) == [("across_extent",)] and cond["covariates"].iloc[0] == ("median_range",)
    assert free["covariates"].iloc[0] == () and len(free) == 3
    acc_free = free.set_index("subset").loc[[("across_extent",)], "accuracy"].iloc[0]
    assert cond["accuracy"].iloc[0] > 0.9 > acc_free + 0.15
    # another covariate by name: max_speed conditions, median_range is searched
    other = transfer_search(f, y, g, names=("across_extent", "median_range", "max_speed"), log_features=(),
                            n_jobs=1, covariates=("max_speed",))
    assert set(other["covariates"]) == {("max_speed",)} and len(other) == 3
    prof = learn_profile(f, y, A, selection="transfer", groups=g, feature_names=names, log_features=(),
                         subset_rule="balanced_one_se", n_jobs=1)
    assert prof.covariate_features == ("median_range",) and prof.feature_subset == ("across_extent", "median_range")


def test_forced_speed_recovers_end_on_bikes_that_the_speed_free_pick_loses() -> None:
    f, y, g = _design()
    kw = dict(selection="transfer", groups=g, feature_names=NAMES + ("median_range",), log_features=(),
              subset_rule="balanced_one_se", n_jobs=1)
    plain = learn_profile(f, y, A, **kw)
    forced = learn_profile(f, y, A, forced_features=("max_speed",), **kw)
    assert "max_speed" not in plain.feature_subset
    assert "max_speed" in forced.feature_subset and forced.selection["forced_features"] == ["max_speed"]
    assert forced.selection["n_subsets"] == 2 ** 3
    # the new log: half of its bikes seen end-on (along like a pedestrian's)
    new_f, new_y = _tracks({"bike": 40, "pedestrian": 150, "car": 110}, seed=99, end_on_share=0.5)
    end_on = np.zeros(len(new_y), dtype=bool)
    end_on[:20] = True
    res = {}
    for name, prof in (("plain", plain), ("forced", forced)):
        lab, _ = label_tracks(new_f, prof, prior_strength=100.0, prior_share=0.45)
        res[name] = (np.mean(lab[end_on] == "bike"), np.mean(lab[new_y == "pedestrian"] == "pedestrian"),
                     np.mean(lab == new_y))
    # without speed the end-on bikes go to pedestrian; with it they are bikes, at no cost to the walkers
    assert res["plain"][0] < 0.3 and res["forced"][0] > 0.9
    assert res["forced"][1] >= 0.97 and res["forced"][2] > res["plain"][2] + 0.05


def test_prefer_breaks_the_one_se_choice_towards_a_feature_only_within_the_error() -> None:
    from trackstamp.learning.selection import best_balanced_subset_within_se
    from trackstamp.records import LABELS

    n = {"bike": 40, "pedestrian": 400, "car": 400}
    hits = {("along_extent",): (30, 300, 300), ("across_extent", "along_extent"): (39, 392, 392),
            ("max_speed", "across_extent", "along_extent"): (39, 390, 392),
            ("max_speed", "min_compact"): (20, 300, 300)}
    rows = []
    for s, h in hits.items():
        rec = {f"recall_{c}": h[i] / n[c] for i, c in enumerate(LABELS)}
        rows.append({"subset": s, "n_features": len(s), "method": "anchored_em", **rec,
                     "balanced_accuracy": float(np.mean(list(rec.values()))), **{f"n_{c}": n[c] for c in LABELS}})
    tab = pd.DataFrame(rows)
    assert best_balanced_subset_within_se(tab)[0] == ("across_extent", "along_extent")
    assert best_balanced_subset_within_se(tab, prefer=("max_speed",))[0] == ("max_speed", "across_extent",
                                                                             "along_extent")
    # the speed subset out of the standard error: the preference yields
    far = tab.copy()
    far.loc[2, "recall_bike"] = 0.5
    far.loc[2, "balanced_accuracy"] = np.mean([0.5, 390 / 400, 392 / 400])
    assert best_balanced_subset_within_se(far, prefer=("max_speed",))[0] == ("across_extent", "along_extent")
