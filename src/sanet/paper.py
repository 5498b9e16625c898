"""The paper's published numbers, in one data-only module every report reads.

Soans, Asali, Hong, Doshi: *SA-Net: Robust State-Action Recognition for Learning from
Observations* (``shared/paper/sa-net.tex``). Accuracies in percent as ``(mean, std)``;
all from the paper's physical data, which is not public. This module imports nothing.
"""

# Table 2: 5-fold CV (split by frame), SA-Net per task, and the two-stream CNN (action only).
TABLE2_SANET = {
    "patrol": {"X": (98.85, 0.02), "Y": (99.97, 0.014), "theta": (99.99, 0.01),
               "action": (99.74, 0.01)},
    "manipulation": {"X": (97.64, 0.02), "Y": (95.22, 0.01), "Z": (96.16, 0.49),
                     "theta": (98.17, 0.04), "action": (99.13, 0.02)},
}  # fmt: skip
TABLE2_TWO_STREAM = {"patrol": {"action": (87.53, 0.61)}, "manipulation": {"action": (84.05, 3.39)}}

# Table 3: the four ablations on the patrol task.
TABLE3_ABLATIONS = {
    "no_relative": {"X": (81.38, 1.50), "Y": (91.44, 1.46), "theta": (91.24, 1.26),
                    "action": (83.63, 1.86)},
    "no_temporal": {"X": (96.56, 0.01), "Y": (98.32, 0.01), "theta": (79.43, 1.33),
                    "action": (78.86, 3.57)},
    "no_depth": {"X": (87.23, 1.50), "Y": (95.12, 1.49), "theta": (83.56, 1.52),
                 "action": (81.12, 1.00)},
    "no_detection": {"X": (68.74, 2.26), "Y": (69.95, 1.26), "theta": (21.65, 2.39),
                     "action": (33.89, 0.96)},
}  # fmt: skip
# Which heads each ablation lowers, as the paper says (Section 4.3).
TABLE3_CLAIMS = {
    "no_relative": ("X", "action"),
    "no_temporal": ("theta", "action"),
    "no_depth": ("X", "theta", "action"),
    "no_detection": ("X", "Y", "theta", "action"),
}

# Table 4: typical conditions on the physical robots.
TABLE4_SANET = {
    "patrol": {"X": (97.23, 0.29), "Y": (98.12, 0.49), "theta": (96.25, 0.67),
               "action": (96.16, 0.68)},
    "manipulation": {"X": (87.56, 0.02), "Y": (89.25, 0.02), "Z": (91.12, 0.03),
                     "theta": (88.32, 0.01), "action": (91.18, 0.01)},
}  # fmt: skip
TABLE4_CENTROID = {
    "X": (94.15, 0.0),
    "Y": (96.13, 0.0),
    "theta": (93.16, 0.0),
    "action": (78.26, 0.68),
}

# Table 5: robustness on the patrol task (background noise; 50% occlusion).
TABLE5 = {
    "SA-Net noise": {"X": (92.65, 0.87), "Y": (96.65, 0.72), "theta": (95.23, 0.40),
                     "action": (95.12, 0.76)},
    "Centroid noise": {"X": (34.20, 6.62), "Y": (44.43, 1.42), "theta": (23.23, 1.31),
                       "action": (42.45, 1.88)},
    "SA-Net occlusion": {"X": (45.15, 0.87), "Y": (54.60, 0.76), "theta": (64.12, 0.99),
                         "action": (46.36, 1.00)},
    "Centroid occlusion": {"X": (18.23, 2.13), "Y": (17.34, 1.57), "theta": (14.42, 0.15),
                           "action": (43.12, 0.80)},
}  # fmt: skip

# Section 4.6: penetrating the patrol by IRL from recognised trajectories, success rate (%).
PENETRATION = {"sanet": (63.3, 8.2), "centroid": (43.9, 7.2)}

# Section 4.5 / Fig. 7: the ROS service on the observer robot (Core i3).
ROS_SERVICE = {"memory_mb": (742.0, 3.0), "seconds_per_prediction": 1.1}
