"""Published values from the thesis (Ch. 4-5), typed in from the text with their source.

Angles in degrees, lengths in metres, exactly as printed. These are reference
data for :mod:`helideck.studies.reproduce` and the tests; nothing computes them.
"""

from __future__ import annotations

#: (alpha, beta) commanded in Table 5.1 / 5.2 [deg].
TABLE_5_1_ANGLES_DEG = ((15, 0), (0, 15), (12, 3), (2, 8), (7, 14), (10, 5), (8, 8))

#: Table 5.1 l1, l2, l3 [m] as printed (row 6 l3 = 0.7071 is a misprint of 0.7101,
#: which Table 5.2, 5.3 and the papers print).
TABLE_5_1_LENGTHS_PRINTED = (
    (0.6131, 0.5010, 0.7256),
    (0.4837, 0.6780, 0.6780),
    (0.5869, 0.5362, 0.7164),
    (0.5434, 0.6330, 0.6630),
    (0.4920, 0.6224, 0.7254),
    (0.5694, 0.5599, 0.7071),
    (0.5434, 0.5882, 0.7079),
)
TABLE_5_1_MISPRINT = (5, 2, 0.7101)  # (row index, column index, corrected value)

#: Table 5.2: phi1, phi2, phi3, alpha, beta [deg] from the printed lengths.
TABLE_5_2 = (
    (90.00, 88.31, 88.83, 14.99, 0.01),
    (86.95, 90.00, 90.00, 0.00, 15.03),
    (89.90, 89.88, 88.58, 11.98, 3.07),
    (89.23, 90.30, 89.66, 1.98, 8.01),
    (87.36, 91.72, 88.04, 6.81, 14.11),
    (89.70, 90.51, 88.55, 9.96, 5.08),
    (89.21, 91.01, 88.49, 7.92, 8.08),
)

#: Table 5.3 (MSC ADAMS): phi1, phi2, phi3, alpha, beta [deg]. Its phi2/phi3
#: columns are shifted by a row against each other (NOTES.md); reproduced in the
#: virtual-prototype issue.
TABLE_5_3 = (
    (90.00, 91.17, 88.31, 15.03, 0.01),
    (86.96, 90.00, 90.00, 0.00, 15.03),
    (89.89, 91.43, 89.88, 12.01, 3.01),
    (89.23, 90.34, 90.30, 1.99, 8.02),
    (87.35, 91.96, 91.72, 6.83, 14.05),
    (89.70, 91.46, 90.51, 9.98, 5.02),
    (89.21, 91.52, 91.02, 7.94, 8.02),
)

#: §4.6: m = 716.66 kg at the centre, w = 7030.5 N -> F1 = F2 = F3 = 2343.5 N;
#: d1' = 0.5013 m, d2' = d3' = 0.25065 m, d2 = d3 = 0.4341 m.
STATICS_MASS_KG = 716.66
STATICS_WEIGHT_N = 7030.5
STATICS_FORCE_N = 2343.5
STATICS_D = {"d1": 0.5013, "d2": 0.4341, "d3": 0.4341, "d1p": 0.5013, "d2p": 0.25065, "d3p": 0.25065}
THESIS_GRAVITY = 9.81  # 7030.5 / 716.66 = 9.8101

#: §4.7: Table 4.1 and (4.39)-(4.42).
HELI_MASS_KG = 4300.0
HELI_WEIGHT_LB = 9479.88
TYRE_LOAD_LB_PRINTED = 2366.97  # (4.39); 9479.88 / 4 = 2369.97
TYRE_PRESSURE_PSI = 68.0
PATCH_AREA_IN2 = 34.8083  # (4.40)
PATCH_MINOR_IN = 5.2744  # (4.41)
PATCH_MAJOR_IN = 8.4391  # (4.42)

#: §5.4.1 / Fig. 5.10: leg displacements from home for |beta| = 15 deg [m].
FIG_5_10_DELTA_L = (-0.1291, 0.0648, 0.0648)

#: (4.2): n = 8 links, j = 9 joints, sum f = 15 -> M = 3.
KUTZBACH = {"n": 8, "j": 9, "sum_f": 15, "M": 3}
