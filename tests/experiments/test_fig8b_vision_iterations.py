"""classifier.logitboost_iterations_vision: the vision LogitBoost's own iteration count (Fig. 8's and
Table 2's vision classifier), leaving the laser LogitBoost at logitboost_iterations."""

import numpy as np
import pytest

from trackstamp.config import TrackstampConfig
from trackstamp.errors import InputError
from trackstamp.learning.classifiers import classifier_from_config


def _cfg(**update):
    return TrackstampConfig().classifier.model_copy(update=update)


def test_vision_iterations_apply_to_vision_only():
    cfg = _cfg(logitboost_iterations=40, logitboost_iterations_vision=120)
    assert classifier_from_config("logitboost", cfg, "vision").n_estimators == 120
    assert classifier_from_config("logitboost", cfg, "laser").n_estimators == 40


def test_none_falls_back_on_logitboost_iterations():
    cfg = _cfg(logitboost_iterations=33, logitboost_iterations_vision=None)
    assert classifier_from_config("logitboost", cfg, "vision").n_estimators == 33


def test_fitted_vision_logitboost_runs_its_iterations():
    rng = np.random.default_rng(3)
    X = rng.normal(size=(90, 4))
    y = np.array(["bike", "car", "pedestrian"])[np.argmax(X[:, :3], axis=1)]
    est = classifier_from_config("logitboost", _cfg(logitboost_iterations_vision=7), "vision").fit(X, y)
    assert est.n_iter_ == 7 and est.stump_feature_.shape == (7, 3)


def test_rejects_zero_iterations():
    with pytest.raises(InputError, match="classifier.logitboost_iterations_vision"):
        TrackstampConfig().updated({"classifier": {"logitboost_iterations_vision": 0}})
