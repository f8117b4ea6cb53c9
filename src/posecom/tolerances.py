"""The one place for numerical tolerances shared across modules."""

#: Slack (m) allowed below the table plane z = 0 for backbone points (rounding only).
TABLE_SLACK = 1e-6
