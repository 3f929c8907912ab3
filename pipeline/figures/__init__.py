"""Figures regenerated from artifacts (matplotlib, Agg backend, deterministic PNG bytes)."""

import matplotlib

matplotlib.use("Agg")
