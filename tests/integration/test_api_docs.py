"""The API reference (docs/api.md) builds from the docstrings without warnings."""

from __future__ import annotations

import sys
import warnings
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.slow
def test_pdoc_builds_the_api_reference(tmp_path):
    pytest.importorskip("pdoc", reason="pdoc is in the dev extra")
    sys.path.insert(0, str(ROOT / "docs"))
    try:
        import build_api
    finally:
        sys.path.pop(0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        build_api.build(tmp_path)
    for page in ("uav_perception_env.html", "controllers.html", "training.html",
                 "uav_perception_env/env.html", "controllers/policy.html", "training/evaluate.html"):
        assert (tmp_path / page).stat().st_size > 1000, page
    env_page = (tmp_path / "uav_perception_env/env.html").read_text()
    assert "UAVPerceptionEnv" in env_page and "Observation Space" in env_page
