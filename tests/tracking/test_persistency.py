"""HMM persistency: learn A by counting (generate then recover), forward filter vs brute force."""

from itertools import product

import numpy as np
import pytest

from trackstamp.tracking.persistency import (
    DEFAULT_TRANSITION_MATRIX,
    HMMPersistency,
    forward_filter,
    learn_transition_matrix,
    observation_matrix,
    transition_counts_from_tracks,
    truth_sequences,
)


def _sample_states(a: np.ndarray, n_tracks: int, length: int, rng: np.random.Generator) -> list[np.ndarray]:
    seqs = []
    for _ in range(n_tracks):
        s = np.empty(length, dtype=np.int64)
        s[0] = rng.integers(2)
        u = rng.random(length)
        for k in range(1, length):
            s[k] = 0 if u[k] < a[s[k - 1], 0] else 1
        seqs.append(s == 0)  # True = Persistent (moving)
    return seqs


def test_learn_transition_matrix_recovers_known_a():
    seed = 20261213
    rng = np.random.default_rng(seed)
    a_true = np.array([[0.97, 0.03], [0.08, 0.92]])
    seqs = _sample_states(a_true, n_tracks=60, length=400, rng=rng)
    a_hat = learn_transition_matrix(seqs)
    np.testing.assert_allclose(a_hat, a_true, atol=0.01, err_msg=f"seed {seed}")
    np.testing.assert_allclose(a_hat.sum(axis=1), 1.0)


def test_counts_and_add_one_smoothing():
    seqs = [np.array([True, True, False, False, True]), np.array([False]), np.array([True, True])]
    counts = transition_counts_from_tracks(seqs)
    np.testing.assert_array_equal(counts, [[2, 1], [1, 1]])
    a = learn_transition_matrix(seqs)
    np.testing.assert_allclose(a, [[3 / 5, 2 / 5], [2 / 4, 2 / 4]])
    # never-seen transitions keep a non-zero probability
    a2 = learn_transition_matrix([np.ones(50, dtype=bool)])
    assert 0 < a2[0, 1] < 0.05 and a2[1, 0] == 0.5


def _brute_force(y: np.ndarray, a: np.ndarray, b: np.ndarray, pi: np.ndarray) -> np.ndarray:
    """P(X_k = Persistent | Y_1..k) by summing the joint over every state path."""
    out = []
    for k in range(1, len(y) + 1):
        num = 0.0
        den = 0.0
        for path in product((0, 1), repeat=k):
            p = pi[path[0]] * b[path[0], 0 if y[0] else 1]
            for i in range(1, k):
                p *= a[path[i - 1], path[i]] * b[path[i], 0 if y[i] else 1]
            den += p
            if path[-1] == 0:
                num += p
        out.append(num / den)
    return np.array(out)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_forward_filter_equals_brute_force(seed):
    rng = np.random.default_rng(seed)
    y = rng.random(8) < 0.6
    a = np.array([[0.9, 0.1], [0.25, 0.75]])
    b = observation_matrix(0.8, 0.6)
    pi = np.array([0.5, 0.5])
    np.testing.assert_allclose(forward_filter(y, a, b, pi), _brute_force(y, a, b, pi), rtol=1e-12)


def test_paper_observation_model_and_monotone_behaviour():
    np.testing.assert_allclose(observation_matrix(), [[0.8, 0.2], [0.4, 0.6]])
    up = forward_filter(np.ones(30, dtype=bool), DEFAULT_TRANSITION_MATRIX)
    down = forward_filter(np.zeros(30, dtype=bool), DEFAULT_TRANSITION_MATRIX)
    assert up[0] == pytest.approx(2 / 3)  # 0.8*0.5 / (0.8*0.5 + 0.4*0.5)
    assert np.all(np.diff(up) > 0) and up[-1] > 0.99
    assert np.all(np.diff(down) < 0) and down[-1] < 0.01


def test_incremental_update_matches_forward_filter_for_many_tracks():
    rng = np.random.default_rng(7)
    y = rng.random((5, 40)) < 0.55
    hmm = HMMPersistency(DEFAULT_TRANSITION_MATRIX)
    p = hmm.initial(y[:, 0])
    got = [p]
    for k in range(1, y.shape[1]):
        p = hmm.update(p, y[:, k])
        got.append(p)
    got = np.array(got).T
    for t in range(5):
        np.testing.assert_allclose(got[t], forward_filter(y[t], DEFAULT_TRANSITION_MATRIX))


def test_bad_matrices_rejected():
    with pytest.raises(ValueError):
        forward_filter(np.ones(3, dtype=bool), np.array([[0.5, 0.6], [0.5, 0.5]]))
    with pytest.raises(ValueError):
        observation_matrix(1.2, 0.5)


def test_truth_sequences_from_observations_and_groundtruth():
    import pandas as pd

    t = np.arange(6) * 0.1
    gt = pd.DataFrame({"t_s": np.r_[t, t], "object_id": [1] * 6 + [2] * 6, "label": "car",
                       "x_m": np.r_[np.full(6, 10.0), np.full(6, 20.0)], "y_m": 0.0, "yaw_rad": 0.0,
                       "length_m": 4.0, "width_m": 2.0,
                       "speed_mps": np.r_[[5, 5, 5, 0, 0, 5], np.zeros(6)]})
    obs = pd.DataFrame({"t_s": np.r_[t, t[:3]], "track_id": [7] * 6 + [8] * 3,
                        "x_m": np.r_[np.full(6, 8.5), [20.0, 25.0, 20.0]], "y_m": 0.0})
    seqs = truth_sequences(obs, gt)
    np.testing.assert_array_equal(seqs[7], [True, True, True, False, False, True])
    np.testing.assert_array_equal(seqs[8], [False, False, False])
    np.testing.assert_array_equal(transition_counts_from_tracks(seqs.values()), [[2, 1], [1, 3]])
