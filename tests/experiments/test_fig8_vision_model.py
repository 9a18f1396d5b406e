"""Fig. 8 with the fusion's vision classifier beside the paper's LogitBoost (``FIG8_CURVES``)."""

from __future__ import annotations

import numpy as np

from tests.experiments.synthetic_set import nearest_prototype_labeller, synthetic_dataset
from trackstamp.config import TrackstampConfig
from trackstamp.experiments.cv import FIG8_CURVES, CVSettings, run_cv


def _run(vision_model: str):
    cfg = TrackstampConfig()
    cfg = cfg.model_copy(update={"classifier": cfg.classifier.model_copy(update={"vision_model": vision_model})})
    ds = synthetic_dataset(seed=21)
    settings = CVSettings(shares=(0.0, 1.0), classifiers=("ld",), n_jobs=1)
    return run_cv(ds, config=cfg, settings=settings, labeller=nearest_prototype_labeller, weights=(0.5, 0.5))


def test_vision_model_curves_equal_logitboost_when_it_is_logitboost():
    res = _run("logitboost")
    assert set(res.folds[0].fig8) == set(FIG8_CURVES)
    for paper, ours in (("supervised", "supervised_vision_model"), ("self_supervised", "self_supervised_vision_model")):
        assert np.allclose(res.fig8(paper), res.fig8(ours)), ours


def test_vision_model_curves_with_another_classifier():
    """With the LD as the fusion's vision model its supervised curve is trained once on clean
    data: right on clean ROIs, hurt by the corrupted ones; it differs from the LogitBoost's."""
    res = _run("ld")
    sup = res.fig8("supervised_vision_model")
    assert len(sup) == 2 and sup[0][0] > 80.0 > sup[1][0]
    assert not np.allclose(res.fig8("supervised_vision_model"), res.fig8("supervised"))
    assert len(res.fig8("self_supervised_vision_model")) == 2
