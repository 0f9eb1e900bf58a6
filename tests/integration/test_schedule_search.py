"""bench/schedule_search.py: a tiny CMA-ES run writes its curve and a best schedule no worse than the base."""

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

from controllers.schedule import PhaseSchedule
from controllers.weights import follower_view

ROOT = Path(__file__).resolve().parents[2]


def _search_module():
    spec = importlib.util.spec_from_file_location("schedule_search", ROOT / "bench" / "schedule_search.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_development_seeds_only():
    search = _search_module()
    assert search.parse_seeds("100-103") == [100, 101, 102, 103]
    with pytest.raises(SystemExit, match="100-199"):
        search.parse_seeds("195-205")


@pytest.mark.slow
def test_tiny_search_writes_curve_and_best(tmp_path, compiled_kernels):
    pytest.importorskip("cma")
    search = _search_module()
    search.main(["--seeds", "100-101", "--generations", "1", "--popsize", "2", "--max-steps", "12",
                 "--worlds", "2", "--threads", "1", "--out", str(tmp_path)])
    curve = json.loads((tmp_path / "curve.json").read_text())
    best = json.loads((tmp_path / "best.json").read_text())
    assert [c["generation"] for c in curve] == [0, 1] and curve[1]["evaluations"] == 3
    assert best["best"]["objective"] == curve[1]["best_objective"] <= best["base"]["objective"]
    assert sorted(best["base"]["per_seed"]) == ["100", "101"] and best["seeds"] == [100, 101]
    schedule = PhaseSchedule.from_vector(np.array(best["best_vector"]), follower_view())
    assert PhaseSchedule.from_dict(best["schedule"], follower_view()) == schedule
