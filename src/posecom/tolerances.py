"""The one place for numerical tolerances shared across modules."""

#: Curvature-arc products |κ s| below this use the series form of the section transform.
SERIES_KS = 1e-3

#: Distances (m) below this count as zero, e.g. in the complete-wrap hull test.
LENGTH_EPS = 1e-9

#: Angles (rad) below this count as zero.
ANGLE_EPS = 1e-12

#: Slack (m) allowed below the table plane z = 0 for backbone points (rounding only).
TABLE_SLACK = 1e-6
