"""results.json has exactly the agreed schema; the summary rows and tables render."""

from __future__ import annotations

import json

import numpy as np
import pytest

from tests.experiments.synthetic_set import nearest_prototype_labeller, synthetic_dataset
from trackstamp.config import TrackstampConfig
from trackstamp.experiments.cv import CVSettings, run_cv
from trackstamp.experiments.reproduce import (
    RESULTS_KEYS,
    build_results,
    check_results_schema,
    summary_rows,
)
from trackstamp.experiments.tables import tables_markdown


@pytest.fixture(scope="module")
def cv_result():
    ds = synthetic_dataset(seed=21)
    settings = CVSettings(n_folds=5, shares=(0.0, 0.5, 1.0), n_jobs=1)
    return run_cv(ds, config=TrackstampConfig(), settings=settings, labeller=nearest_prototype_labeller,
                  weights=(0.6, 0.4))


def _fig6():
    return {"em_best_accuracy": 95.0, "hierarchical_best_accuracy": 90.0, "spectral_best_accuracy": 93.0,
            "max_speed_only_accuracy": 60.0, "best_subsets": [["max_speed", "min_num_cells"]], "extra": 1}


def test_results_json_has_exactly_the_schema(cv_result, tmp_path):
    res = build_results(_fig6(), cv_result, {"total_s": 1.0})
    assert set(res) == {"fig6", "table2", "table3", "table7", "table8", "fig8", "timings_s"}
    assert set(res["fig6"]) == {"em_best_accuracy", "hierarchical_best_accuracy", "spectral_best_accuracy",
                                "max_speed_only_accuracy", "best_subsets"}
    assert set(res["table2"]) == {f"{c}_{s}_{lab}" for c in ("logitboost", "svm", "ld")
                                  for s in ("laser", "vision") for lab in ("UL", "TL")}
    assert set(res["table3"]) == {"laser_svm_ul", "vision_logitboost_ul", "combined_ul"}
    assert set(res["table7"]) == {"combined_general"} and set(res["table8"]) == {"no_speed_combined_general"}
    assert set(res["fig8"]) == {"corrupted_share", "supervised", "self_supervised"}
    assert res["fig8"]["corrupted_share"] == [0.0, 50.0, 100.0]
    for v in list(res["table2"].values()) + list(res["table3"].values()) + res["fig8"]["supervised"]:
        assert len(v) == 2 and 0.0 <= v[0] <= 100.0 and v[1] >= 0.0  # percent, [mean, sd]
    # round trip through JSON
    p = tmp_path / "results.json"
    p.write_text(json.dumps(res))
    check_results_schema(json.loads(p.read_text()))
    assert set(RESULTS_KEYS) == set(res)


def test_schema_check_refuses_extra_or_missing_keys(cv_result):
    res = build_results(_fig6(), cv_result, {})
    bad = dict(res, extra={})
    with pytest.raises(ValueError):
        check_results_schema(bad)
    bad = {k: v for k, v in res.items() if k != "table8"}
    with pytest.raises(ValueError):
        check_results_schema(bad)
    bad = dict(res, fig8=dict(res["fig8"], combined=[]))
    with pytest.raises(ValueError):
        check_results_schema(bad)


def test_summary_rows_and_tables_render(cv_result):
    res = build_results(_fig6(), cv_result, {"total_s": 12.0})
    rows = summary_rows(res)
    assert all(len(r) == 3 and all(isinstance(x, str) for x in r) for r in rows)
    assert any(r[0].startswith("Table 3") for r in rows)
    fig6_row = {"ours": rows[0][0], "paper": summary_rows(res, "paper")[0][0]}
    assert "11 features" in fig6_row["ours"] and "paper's 9" in fig6_row["paper"]
    md = "\n".join(tables_markdown(cv_result))
    for t in ("Table 2", "Table 3", "Table 5", "Table 6", "Table 7", "Table 8"):
        assert t in md
    assert np.isfinite(cv_result.confusion("combined_general")).all()
