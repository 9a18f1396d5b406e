"""Bayesian averaging (eq. 10) and the model weights learned on a design set."""

import numpy as np
import pytest

from trackstamp.learning.fusion import bayesian_average, learn_model_weights


def random_probas(rng, n, c=3):
    return rng.dirichlet(np.ones(c), size=n)


def test_rows_sum_to_one_and_weighted_mean():
    rng = np.random.default_rng(30)
    a, b = random_probas(rng, 100), random_probas(rng, 100)
    out = bayesian_average([a, b], np.array([0.7, 0.3]))
    np.testing.assert_allclose(out.sum(axis=1), 1.0)
    np.testing.assert_allclose(out, 0.7 * a + 0.3 * b)
    # Unnormalised weights mean the same thing.
    np.testing.assert_allclose(bayesian_average([a, b], np.array([7.0, 3.0])), out)


def test_missing_vision_gives_laser_alone():
    rng = np.random.default_rng(31)
    laser, vision = random_probas(rng, 50), random_probas(rng, 50)
    vision[::3] = np.nan  # no ROI for every third sample
    out = bayesian_average([laser, vision], np.array([0.6, 0.4]))
    np.testing.assert_allclose(out[::3], laser[::3])
    keep = np.ones(50, bool)
    keep[::3] = False
    np.testing.assert_allclose(out[keep], 0.6 * laser[keep] + 0.4 * vision[keep])
    np.testing.assert_allclose(bayesian_average([laser, None], np.array([0.6, 0.4])), laser)


def test_no_model_present_is_uniform():
    nan = np.full((2, 3), np.nan)
    np.testing.assert_allclose(bayesian_average([nan, nan], np.array([0.5, 0.5])), 1 / 3)


def test_bad_inputs():
    p = np.full((4, 3), 1 / 3)
    with pytest.raises(ValueError):
        bayesian_average([p, p], np.array([1.0]))
    with pytest.raises(ValueError):
        bayesian_average([p, np.full((5, 3), 1 / 3)], np.array([1.0, 1.0]))
    with pytest.raises(ValueError):
        bayesian_average([p, p], np.array([1.0, -1.0]))
    with pytest.raises(ValueError):
        bayesian_average([None, None], np.array([1.0, 1.0]))


def simulated_model(rng, y, accuracy, wrong_peak=0.7):
    """Posteriors whose argmax is right with probability ``accuracy``; right answers peak at
    0.7 over a random 0.3, wrong ones at ``wrong_peak`` (less sure when wrong, if lower)."""
    n = y.size
    right = rng.random(n) < accuracy
    pred = np.where(right, y, (y + rng.integers(1, 3, n)) % 3)
    p = rng.dirichlet(np.ones(3), size=n) * 0.3
    p[np.arange(n), pred] += np.where(right, 0.7, wrong_peak)
    return p / p.sum(axis=1, keepdims=True)


def test_weights_recover_known_accuracies():
    rng = np.random.default_rng(32)
    y = rng.integers(0, 3, 4000)
    laser, vision = simulated_model(rng, y, 0.95), simulated_model(rng, y, 0.80)
    w = learn_model_weights([laser, vision], y)
    np.testing.assert_allclose(w, np.array([0.95, 0.80]) / 1.75, atol=0.01)
    names = np.array(["bike", "pedestrian", "car"])[y]
    np.testing.assert_allclose(learn_model_weights([laser, vision], names), w)
    wl = learn_model_weights([laser, vision], y, method="likelihood")
    assert wl[0] > wl[1] and wl.sum() == pytest.approx(1.0)


def test_weights_use_only_rows_where_model_present():
    rng = np.random.default_rng(33)
    y = rng.integers(0, 3, 3000)
    laser = simulated_model(rng, y, 0.9)
    vision = simulated_model(rng, y, 0.9)
    vision[y == 0] = np.nan  # vision never sees class 0 here; its accuracy on the rest is 0.9
    w = learn_model_weights([laser, vision], y)
    np.testing.assert_allclose(w, [0.5, 0.5], atol=0.02)


def test_fusion_of_independent_models_beats_each():
    rng = np.random.default_rng(34)
    y = rng.integers(0, 3, 5000)
    laser, vision = simulated_model(rng, y, 0.85, 0.35), simulated_model(rng, y, 0.85, 0.35)
    fused = bayesian_average([laser, vision], learn_model_weights([laser, vision], y))
    acc = [np.mean(np.argmax(p, axis=1) == y) for p in (laser, vision, fused)]
    assert acc[2] > max(acc[:2]) + 0.02


def test_per_class_weights():
    # Laser reliable on cars, vision on pedestrians: per-class weights recover that split.
    rng = np.random.default_rng(35)
    y = rng.integers(0, 3, 6000)
    laser = simulated_model(rng, y, 0.9)
    vision = simulated_model(rng, y, 0.9)
    worse_l = (y == 1) & (rng.random(y.size) < 0.5)  # laser confuses half the pedestrians
    laser[worse_l] = laser[worse_l][:, [1, 0, 2]]
    worse_v = (y == 2) & (rng.random(y.size) < 0.5)  # vision confuses half the cars
    vision[worse_v] = vision[worse_v][:, [0, 2, 1]]
    w = learn_model_weights([laser, vision], y, method="per_class_accuracy")
    assert w.shape == (2, 3)
    np.testing.assert_allclose(w.sum(axis=0), 1.0)
    assert w[1, 1] > w[0, 1] and w[0, 2] > w[1, 2]
    out = bayesian_average([laser, vision], w)
    np.testing.assert_allclose(out.sum(axis=1), 1.0)
    vision_nan = vision.copy()
    vision_nan[:10] = np.nan
    np.testing.assert_allclose(bayesian_average([laser, vision_nan], w)[:10], laser[:10])
    with pytest.raises(ValueError):
        bayesian_average([laser, vision], np.ones((2, 4)))
