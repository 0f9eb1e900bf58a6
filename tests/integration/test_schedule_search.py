"""bench/schedule_search.py: a generation flown at once equals it flown candidate by candidate; a tiny
CMA-ES run writes its curve and a best schedule no worse than the base; the held-aside check."""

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
                 "--threads", "1", "--holdout", "150", "--out", str(tmp_path)])
    curve = json.loads((tmp_path / "curve.json").read_text())
    best = json.loads((tmp_path / "best.json").read_text())
    assert [c["generation"] for c in curve] == [0, 1] and curve[1]["evaluations"] == 3
    assert best["best"]["objective"] == curve[1]["best_objective"] <= best["base"]["objective"]
    assert sorted(best["base"]["per_seed"]) == ["100", "101"] and best["seeds"] == [100, 101]
    schedule = PhaseSchedule.from_vector(np.array(best["best_vector"]), follower_view())
    assert PhaseSchedule.from_dict(best["schedule"], follower_view()) == schedule
    assert (tmp_path / "curve.png").stat().st_size > 0
    held = json.loads((tmp_path / "holdout.json").read_text())
    assert held["seeds"] == [150] and held["best_vector"] == best["best_vector"]
    assert held["best_minus_base"]["distance_error"]["point"] == pytest.approx(
        held["best"]["distance_error_mean"] - held["base"]["distance_error_mean"])


def test_holdout_seeds_must_not_repeat_search_seeds(tmp_path):
    search = _search_module()
    with pytest.raises(SystemExit, match=r"must not repeat a search seed \(both hold \[101\]\)"):
        search.main(["--seeds", "100-101", "--holdout", "101-102", "--out", str(tmp_path)])


@pytest.mark.slow
def test_generation_at_once_equals_one_candidate_after_the_other(compiled_kernels):
    search = _search_module()
    base = follower_view()
    schedules = [PhaseSchedule.from_vector(np.zeros(8), base),
                 PhaseSchedule.from_vector(np.array([0.8, -1.0, 0.5, 0.4, -0.6, 0.7, -0.3, -0.2]), base),
                 PhaseSchedule.from_vector(np.array([-0.5, 0.9, -0.8, 0.1, 0.3, -0.4, 0.6, 0.3]), base)]
    evaluate = search.Evaluator("UAVPerception/FollowRandom-v0", [100, 101], 3, 2, max_steps=20)
    try:
        at_once = evaluate(schedules)
        serial = evaluate.serially(schedules)
    finally:
        evaluate.close()
    assert [[e.seed for e in eps] for eps in at_once] == [[100, 101]] * 3
    assert all(search.same_episodes(a, b) for a, b in zip(at_once, serial, strict=True))
    # the candidates differ (the check compares something): another schedule, other episodes
    assert not search.same_episodes(at_once[0], at_once[1])
    assert at_once[0][0].distance_error != at_once[1][0].distance_error
