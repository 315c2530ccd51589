"""Analysis of run records: metrics (NEES, NIS, RMSE) and consistency bounds."""

from beliefsim.metrics import chi2_band, ellipse_scale, nees, nis, rmse

__all__ = ["chi2_band", "ellipse_scale", "nees", "nis", "rmse"]
