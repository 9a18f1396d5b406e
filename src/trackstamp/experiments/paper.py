"""The paper's figures (Katz et al., §4.4–6), in percent, as printed: the "paper" column."""

from __future__ import annotations

FIG6 = {"em_best_accuracy": 92.81, "max_speed_only_accuracy": 63.69,
        "best_subsets": [["max_asp_ratio", "max_compact", "min_num_cells", "max_speed"],
                         ["max_asp_ratio", "min_connect", "min_num_cells", "max_speed"]]}
"""Hierarchical and spectral best accuracies are only plotted (Fig. 6), not printed."""

TABLE2 = {
    "logitboost_laser_UL": (93.37, 1.37), "logitboost_laser_TL": (97.37, 0.69),
    "logitboost_vision_UL": (92.95, 0.83), "logitboost_vision_TL": (95.18, 1.06),
    "svm_laser_UL": (94.51, 0.86), "svm_laser_TL": (96.02, 0.66),
    "svm_vision_UL": (91.47, 1.94), "svm_vision_TL": (92.95, 0.47),
    "ld_laser_UL": (82.41, 2.31), "ld_laser_TL": (92.04, 0.91),
    "ld_vision_UL": (84.6, 2.0), "ld_vision_TL": (92.17, 1.54),
}
CLUSTERING_IN_CV = (96.22, 0.83)
TABLE3 = {"laser_svm_ul": (94.51, 0.86), "vision_logitboost_ul": (92.95, 0.83), "combined_ul": (96.49, 0.5)}
TABLE4 = {"em_labelling_s": (25.18, 9.87), "svm_laser_train_s": (0.44, 0.03), "svm_laser_infer_s": (0.02, 0.01),
          "logitboost_vision_train_s": (21.65, 0.62), "logitboost_vision_infer_s": (0.41, 0.02)}
"""Matlab; training per whole training set, inference per data point (the paper's units)."""
TABLE5 = [[88.72, 3.8, 7.49], [0.66, 94.83, 4.51], [1.83, 1.09, 97.08]]
TABLE6 = {"precision": {"bike": (82.15, 18.63), "pedestrian": (94.85, 1.1), "car": (97.08, 0.21)},
          "recall": {"bike": (96.86, 1.44), "pedestrian": (92.04, 13.69), "car": (89.5, 8.11)}}
TABLE7 = {"combined_general": (95.78, 0.09),
          "confusion": [[77.14, 5.71, 17.14], [0.55, 94.13, 5.32], [2.04, 1.43, 96.53]]}
TABLE8 = {"no_speed_combined_general": (94.46, 0.84),
          "precision_all": {"bike": (71.11, 10.08), "pedestrian": (94.12, 1.24), "car": (96.53, 0.67)},
          "precision_no_speed": {"bike": (26.33, 14.0), "pedestrian": (92.29, 1.85), "car": (95.31, 0.79)},
          "recall_all": {"bike": (96.64, 0.7), "pedestrian": (91.14, 10.44), "car": (82.32, 8.42)},
          "recall_no_speed": {"bike": (75.67, 37.84), "pedestrian": (59.83, 4.79), "car": (83.01, 9.79)}}
FIG8 = "self-supervised stays above 90 % at every corruption level; supervised falls (to ~30-40 % at 100 %, read off the plot)"
DATA = {"persistent": "2286 samples, 171 persistent tracks", "general": "2822 samples, 364 tracks",
        "design": "153 annotated tracks", "log": "60 min of Sydney campus driving"}
