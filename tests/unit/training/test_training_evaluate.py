"""Metrics, IQM and the stratified bootstrap on known inputs; writers and plots."""

import csv
import json
import math

import gymnasium as gym
import numpy as np
import pytest

from training.evaluate import (
    EpisodeMetrics,
    episodes_from_rows,
    evaluate,
    iqm,
    pool_policies,
    run_episode,
    stratified_bootstrap,
    summarize,
)
from training.report import plot_metric_bars, read_episodes_csv, summary_markdown, write_episodes_csv, write_summary
from training.residual import HoverPolicy


def test_iqm_is_the_mean_of_the_middle_half():
    x = np.array([0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 100.0])
    assert iqm(x) == pytest.approx(np.mean([2.0, 3.0, 4.0, 5.0]))
    assert iqm(np.arange(4.0)) == pytest.approx(1.5)


def test_stratified_bootstrap_resamples_within_strata():
    # Every stratified resample keeps four 0s and four 1s, so the pooled mean is exactly 0.5;
    # an unstratified bootstrap of the same pooled values would spread.
    iv = stratified_bootstrap([np.zeros(4), np.ones(4)], "mean", n_resamples=500)
    assert (iv.point, iv.low, iv.high, iv.n) == (0.5, 0.5, 0.5, 8)


def test_bootstrap_interval_brackets_the_point_and_shrinks_with_data():
    rng = np.random.default_rng(0)
    small = stratified_bootstrap([rng.normal(1.0, 1.0, 10)], "iqm", seed=1)
    large = stratified_bootstrap([rng.normal(1.0, 1.0, 1000)], "iqm", seed=1)
    for iv in (small, large):
        assert iv.low <= iv.point <= iv.high
    assert (large.high - large.low) < 0.5 * (small.high - small.low)
    assert large.low < 1.0 < large.high
    assert large.excludes_zero()
    assert not stratified_bootstrap([np.array([-1.0, 1.0, -1.0, 1.0])], "mean").excludes_zero()


def test_bootstrap_edge_cases():
    assert math.isnan(stratified_bootstrap([np.array([np.nan])], "iqm").point)
    iv = stratified_bootstrap([np.array([2.0])], "mean")
    assert (iv.point, iv.low, iv.high, iv.n) == (2.0, 2.0, 2.0, 1)
    with pytest.raises(ValueError, match="aggregate must be one of"):
        stratified_bootstrap([np.ones(3)], "median")
    with pytest.raises(ValueError, match="confidence must be in"):
        stratified_bootstrap([np.ones(3)], "mean", confidence=1.5)


def _episode(policy, env_id, seed, **values):
    base = dict(policy=policy, env_id=env_id, seed=seed, steps=10, termination_reason="", success=1.0,
                collision=0.0, in_view_fraction=1.0, min_obstacle_distance=1.0, tracking_error=math.nan,
                distance_error=0.1, control_effort=0.01, constraint_violation_fraction=0.0, fov_violation_steps=0,
                obstacle_violation_steps=0, speed_violation_steps=0, body_rate_violation_steps=0,
                saturated_steps=0, compute_ms=1.0, compute_ms_max=2.0, episode_return=5.0)
    base.update(values)
    return EpisodeMetrics(**base)


def test_summarize_paired_differences():
    eps = []
    for env in ("A", "B"):
        for s in range(6):
            eps.append(_episode("ref", env, s, in_view_fraction=0.5 + 0.01 * s))
            eps.append(_episode("new", env, s, in_view_fraction=0.6 + 0.01 * s))
    summary = summarize(eps, reference="ref", n_resamples=300)
    diff = summary["differences"]["new"]["in_view_fraction"]
    assert diff.point == pytest.approx(0.1) and diff.low == pytest.approx(0.1) and diff.excludes_zero()
    assert summary["policies"]["ref"]["in_view_fraction"].point == pytest.approx(np.mean([0.51, 0.52, 0.53, 0.54]))
    assert summary["policies"]["new"]["tracking_error"].n == 0
    with pytest.raises(ValueError, match="reference must be one of"):
        summarize(eps, reference="nmpc")


def test_summarize_minus_its_base():
    """A residual agent +0.02 over its base on every scenario, the base +0.1 over the reference: the agent's
    difference to the reference is 0.12, its difference to its base 0.02, both excluding 0; the markdown and the
    csv carry the base table with the base's label."""
    eps = []
    for env in ("A", "B"):
        for s in range(6):
            view = 0.5 + 0.03 * s
            eps += [_episode("nmpc", env, s, in_view_fraction=view),
                    _episode("base", env, s, in_view_fraction=view + 0.1),
                    _episode("residual", env, s, in_view_fraction=view + 0.12)]
    summary = summarize(eps, reference="nmpc", n_resamples=300, bases={"residual": "base"})
    assert summary["differences"]["residual"]["in_view_fraction"].point == pytest.approx(0.12)
    minus_base = summary["base_differences"]["residual"]["in_view_fraction"]
    assert minus_base.point == pytest.approx(0.02) and minus_base.low == pytest.approx(0.02)
    assert minus_base.excludes_zero() and list(summary["base_differences"]) == ["residual"]
    text = summary_markdown(summary)
    table = text[text.index("minus its base"):]
    row = next(line for line in table.splitlines() if line.startswith("| residual |"))
    assert row.startswith("| residual | base | ") and "0.020 [0.020, 0.020] *" in row
    for bad in ({"residual": "hover"}, {"ghost": "base"}, {"base": "base"}):
        with pytest.raises(ValueError, match="needs two different evaluated policies"):
            summarize(eps, bases=bad)


def test_summary_csv_names_what_each_difference_is_against(tmp_path):
    eps = [_episode(p, "A", s, in_view_fraction=v + 0.01 * s) for s in range(4)
           for p, v in (("nmpc", 0.5), ("base", 0.6), ("residual", 0.65))]
    paths = write_summary(summarize(eps, reference="nmpc", n_resamples=50, bases={"residual": "base"}), tmp_path)
    rows = list(csv.DictReader(paths["csv"].open()))
    view = {(r["kind"], r["policy"], r["versus"]): float(r["point"]) for r in rows if r["metric"] == "in_view_fraction"}
    assert view[("base_difference", "residual", "base")] == pytest.approx(0.05)
    assert view[("difference", "residual", "nmpc")] == pytest.approx(0.15)
    assert view[("policy", "residual", "")] == pytest.approx(0.665)


def test_pooled_policy_is_the_per_scenario_mean_of_its_runs():
    """Two training runs, +0.1 and +0.3 over the reference on every seed: the pool is +0.2 on each scenario."""
    eps = []
    for s in range(8):
        eps.append(_episode("ref", "A", s, in_view_fraction=0.5))
        eps.append(_episode("run0", "A", s, in_view_fraction=0.6))
        eps.append(_episode("run1", "A", s, in_view_fraction=0.8 + 0.01 * s))
    eps[-1] = _episode("run1", "A", 7, in_view_fraction=0.87, termination_reason="crash", success=0.0)
    pooled = pool_policies(eps, "runs", ["run0", "run1"])
    assert len(pooled) == 8 and {e.policy for e in pooled} == {"runs"}
    by_seed = {e.seed: e for e in pooled}
    assert by_seed[3].in_view_fraction == pytest.approx(0.715) and by_seed[3].termination_reason == ""
    assert by_seed[7].termination_reason == "crash" and by_seed[7].success == pytest.approx(0.5)
    summary = summarize(eps + pooled, reference="ref", n_resamples=300)
    diff = summary["differences"]["runs"]["in_view_fraction"]
    assert diff.n == 8 and diff.point == pytest.approx(np.mean([0.21, 0.215, 0.22, 0.225]))  # IQM of 0.2 + 0.005 s
    assert summary["policies"]["runs"]["terminated"].point == pytest.approx(1 / 8)
    with pytest.raises(ValueError, match="no episodes for \\['run2'\\]"):
        pool_policies(eps, "runs", ["run0", "run2"])
    with pytest.raises(ValueError, match="already a policy"):
        pool_policies(eps, "ref", ["run0"])


def test_run_episode_reduces_the_step_infos():
    env = gym.make("UAVPerception/Follow-v0")
    m = run_episode(env, HoverPolicy.from_env(env), seed=0, label="hover")
    # Hovering at the start while the target flies away: in view only while it is ahead.
    env2 = gym.make("UAVPerception/Follow-v0")
    obs, info = env2.reset(seed=0)
    action = HoverPolicy.from_env(env2).predict(obs)[0]
    in_view, total, errors = [], 0.0, []
    d_target = info["scenario"].d_target
    while True:
        obs, r, term, trunc, info = env2.step(action)
        in_view.append(info["target_in_fov"])
        errors.append(abs(info["target_distance"] - d_target))
        total += r
        if term or trunc:
            break
    duration = env.unwrapped.scenario.duration
    assert m.steps == len(in_view) == round(duration / env.unwrapped.sim_config.control_period)
    assert m.in_view_fraction == pytest.approx(np.mean(in_view))
    assert m.episode_return == pytest.approx(total)
    # It survives without violating a constraint but loses the target: not a success.
    assert m.in_view_fraction < 0.5 and m.success == 0.0 and m.collision == 0.0 and m.termination_reason == ""
    assert math.isnan(m.tracking_error) and m.distance_error == pytest.approx(np.mean(errors))
    # after the approach: the steps that end after 1.5 s, step 101 (t = 1.515 s) on
    period = env.unwrapped.sim_config.control_period
    assert m.distance_error_late == pytest.approx(np.mean(errors[100:]))
    assert round(1.5 / period) == 100 and m.distance_error_late != pytest.approx(m.distance_error)


def test_evaluate_write_and_read_back(tmp_path):
    eps = evaluate("geometric", ["UAVPerception/Follow-v0", "UAVPerception/TrackTrajectory-v0"], [0, 1],
                   max_steps=40)
    assert [(e.env_id, e.seed) for e in eps] == [("UAVPerception/Follow-v0", 0), ("UAVPerception/Follow-v0", 1),
                                                 ("UAVPerception/TrackTrajectory-v0", 0),
                                                 ("UAVPerception/TrackTrajectory-v0", 1)]
    assert all(e.steps == 40 for e in eps)
    assert not math.isnan(eps[-1].tracking_error) and math.isnan(eps[-1].distance_error)
    path = write_episodes_csv(eps, tmp_path / "episodes.csv")
    back = episodes_from_rows(read_episodes_csv(path))
    assert [e.as_row()["return"] for e in back] == pytest.approx([e.as_row()["return"] for e in eps])
    summary = summarize(eps, n_resamples=100)
    paths = write_summary(summary, tmp_path)
    data = json.loads(paths["json"].read_text())
    assert data["policies"]["geometric"]["in_view_fraction"]["n"] == 4
    assert "| geometric |" in paths["md"].read_text()
    assert plot_metric_bars(summary, tmp_path / "m.png").stat().st_size > 1000
    with pytest.raises(ValueError, match="seeds must be a non-empty"):
        evaluate("geometric", ["UAVPerception/Follow-v0"], [])


def test_one_value_has_no_interval_and_never_excludes_zero():
    iv = stratified_bootstrap([np.array([3.0])], "mean")
    assert not iv.excludes_zero()
    from training.report import format_interval

    assert format_interval(iv) == "3.000"
