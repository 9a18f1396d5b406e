"""``reproduce(quick=True)`` end to end on simulated logs (slow: a few minutes)."""

from __future__ import annotations

import json

import pytest

from trackstamp.experiments.reproduce import (
    RESULTS_KEYS,
    check_results_schema,
    reproduce,
    summary_rows,
)


@pytest.mark.slow
def test_reproduce_quick_writes_report_figures_and_results(tmp_path):
    out = tmp_path / "repro"
    res = reproduce(out, quick=True)
    check_results_schema(res)
    on_disk = json.loads((out / "results.json").read_text())
    check_results_schema(on_disk)
    assert set(on_disk) == set(RESULTS_KEYS)
    report = (out / "report.md").read_text()
    for title in ("Fig. 6", "Table 2", "Table 3", "Table 4", "Table 5", "Table 6", "Table 7", "Table 8", "Fig. 8",
                  "Online retraining"):
        assert title in report, title
    for png in ("fig6.png", "fig8.png", "confusion_combined_UL.png", "online.png"):
        assert (out / "figures" / png).is_file(), png
    assert len(on_disk["fig8"]["supervised"]) == len(on_disk["fig8"]["corrupted_share"]) == 3
    assert summary_rows(on_disk)
