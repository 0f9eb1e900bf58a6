"""Shared test setup: matplotlib renders off-screen (Agg) in every test."""

import matplotlib

matplotlib.use("Agg")
