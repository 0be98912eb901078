"""The paper's published numbers (``../shared/paper.md``, its two result tables).

Position tracking under faults (m) and attitude RMSE under faults (rad), by controller.
"""

__all__ = ["POSITION_TABLE", "ATTITUDE_TABLE", "POSITION_COLUMNS", "ATTITUDE_COLUMNS"]

#: (metric, channel) columns of the position table.
POSITION_COLUMNS = (("rmse", "x"), ("rmse", "y"), ("rmse", "z"),
                    ("max_error", "x"), ("max_error", "y"), ("max_error", "z"))
ATTITUDE_COLUMNS = (("rmse", "roll"), ("rmse", "pitch"), ("rmse", "yaw"))

POSITION_TABLE = {
    "pid": (0.45, 0.52, 0.38, 0.89, 0.95, 0.72),
    "smc": (0.22, 0.25, 0.19, 0.51, 0.58, 0.44),
    "ndo-smc": (0.08, 0.09, 0.07, 0.18, 0.21, 0.16),
}
ATTITUDE_TABLE = {
    "pid": (0.035, 0.041, 0.028),
    "smc": (0.018, 0.022, 0.015),
    "ndo-smc": (0.006, 0.007, 0.005),
}
