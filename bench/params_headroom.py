"""Headroom of the NMPC-parameter action (issue 13 section 3): hand-made parameter policies on development seeds.

Before training more, this asks whether *any* choice of the agent's action (``training.params``: log-factors
on the searched schedule's distance, centering and velocity weights and a desired-distance offset, held
``hold`` control steps) beats the searched schedule (action 0, ``nmpc_schedule``) on the metrics of the
issue's goal. Each rule below maps a world's last step (its ``info``, the held action, the episode time) to
the next action; every rule flies the same scenarios in :class:`training.params.ParamsVecEnv` (the training
env, the NMPCs of all worlds in one batch). Per episode it reports the benchmark's metrics, the distance error
after the approach (t > 1.5 s), the signed follow-phase error (mean d - d*), the env's return (the reward SAC
optimises) and the search's J (``bench/schedule_search.py``).

    python bench/params_headroom.py --seeds 100:116 --out results/params/headroom.json

``--reward paired`` flies the rules in the paired training env (``params.reward="paired"``: a shadow world per
world flying action 0 on the same scenario) and adds each episode's sum of the training env's rewards
(``reward_sum``; paired: steps x (J_base - J_rule)), the signal a paired-reward agent learns from.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Callable
from pathlib import Path

import gymnasium as gym
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from controllers.schedule import APPROACH_TIME, SEARCH_PRICES  # noqa: E402
from training.benchmark import parse_seeds  # noqa: E402
from training.config import ParamsConfig  # noqa: E402
from training.envs import make_env  # noqa: E402
from training.params import ParamsVecEnv, action_names, params_action_space  # noqa: E402

ENV = "UAVPerception/FollowRandom-v0"
Rule = Callable[[dict, np.ndarray, float, np.random.Generator], np.ndarray]
"""(last step info, held action, episode time [s], rng) -> the next action (inside the Box)."""


class StepLog(gym.Wrapper):
    """Keeps each step's time, signed distance error d - d*, in-view flag, violation flag and reward."""

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        self.d_target = info["scenario"].d_target
        self.period = float(self.env.unwrapped.sim_config.control_period)
        self.rows: list[tuple[float, float, float, float, float]] = []
        return obs, info

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        cv = info["constraint_violations"]
        self.rows.append((len(self.rows) * self.period, info["target_distance"] - self.d_target,
                          float(info["target_in_fov"]), float(cv["obstacle"] or cv["speed"] or cv["body_rate"]),
                          float(reward)))
        if terminated or truncated:
            info["step_log"] = np.array(self.rows)
            info["ended_early"] = bool(terminated)
        return obs, reward, terminated, truncated, info


def episode_row(log: np.ndarray, ended_early: bool) -> dict[str, float]:
    """The metrics of one episode's :class:`StepLog` rows."""
    t, err, view, viol, reward = log.T
    late = t >= APPROACH_TIME
    dist = float(np.mean(np.abs(err)))
    in_view, violations = float(view.mean()), float(viol.mean())
    return {"distance_error": dist, "distance_error_late": float(np.mean(np.abs(err[late]))),
            "signed_error_late": float(np.mean(err[late])), "in_view": in_view, "violations": violations,
            "ended_early": float(ended_early), "return": float(reward.sum()),
            "J": dist + SEARCH_PRICES["view"] * (1 - in_view) + SEARCH_PRICES["violation"] * violations
            + SEARCH_PRICES["early_end"] * float(ended_early)}


def constant(action) -> Rule:
    a = np.asarray(action, np.float32)
    return lambda info, held, t, rng: a


def integral_offset(gain: float, bound: float) -> Rule:
    """Offset integrates -gain (d - d*) dt over the follow phase: integral action on the distance."""
    def rule(info, held, t, rng):
        a = held.copy()
        if t >= APPROACH_TIME:
            a[-1] = np.clip(a[-1] - gain * info["_err"] * info["_hold_time"], -bound, bound)
        return a
    return rule


def distance_gain(gain: float, bound: float) -> Rule:
    """Distance weight's log-factor grows with |d - d*|: push harder when far off."""
    def rule(info, held, t, rng):
        a = np.zeros_like(held)
        a[0] = np.clip(gain * abs(info["_err"]), 0.0, bound)
        return a
    return rule


def random_rule(low: np.ndarray, high: np.ndarray) -> Rule:
    """A new uniform action every hold: how much the parameters change what the NMPC flies."""
    return lambda info, held, t, rng: rng.uniform(low, high).astype(np.float32)


def fly(rule: Rule, seeds: list[int], config: ParamsConfig, threads: int) -> list[dict[str, float]]:
    """Every seed's episode under ``rule``, all worlds at once (with their shadows if ``config.reward`` is
    ``"paired"``); each row also has ``reward_sum``, the episode's sum of the training env's rewards."""
    envs = [StepLog(make_env(ENV)) for _ in seeds]
    shadows = [make_env(ENV) for _ in seeds] if config.reward == "paired" else None
    venv = ParamsVecEnv(envs, config, threads=threads, shadow_envs=shadows)
    venv.seed(seeds[0])  # world i: seeds[0] + i
    assert seeds == list(range(seeds[0], seeds[0] + len(seeds)))
    venv.reset()
    rng = np.random.default_rng(0)
    hold_time = config.hold * venv.controllers[0].control_period
    rows: list[dict[str, float] | None] = [None] * len(seeds)
    sums = np.zeros(len(seeds))
    last = [{"_err": 0.0} for _ in seeds]
    while any(r is None for r in rows):
        actions = []
        for i, c in enumerate(venv.controllers):
            t = c.steps * c.control_period
            a = rule({**last[i], "_hold_time": hold_time}, c.action.copy(), t, rng) if rows[i] is None else c.action
            actions.append(np.clip(a, venv.action_space.low, venv.action_space.high))
        _, rewards, dones, infos = venv.step(np.array(actions))
        for i, info in enumerate(infos):
            if rows[i] is None:
                sums[i] += float(rewards[i])
            if rows[i] is None and dones[i]:
                rows[i] = {**episode_row(info["step_log"], info["ended_early"]), "reward_sum": float(sums[i])}
            elif rows[i] is None:
                last[i] = {"_err": float(info["target_distance"] - envs[i].d_target)}
    venv.close()
    return rows  # type: ignore[return-value]


REPORTED = ("distance_error", "distance_error_late", "signed_error_late", "in_view", "violations", "return", "J")


SIGNAL_PRICES = (50.0, 10.0, 5.0, 1.0, 0.0)
"""The violation prices per violated step at which :func:`paired_signal` reprices the paired J gain."""


def paired_gains(episodes: list[dict], base: list[dict], violation_price: float) -> np.ndarray:
    """Per episode, J(base) - J(episode) with ``violation_price`` in place of J's 50 (the other prices J's):
    the paired reward's sum over a full episode per step (``training.params.ParamsVecEnv``, ``"paired"``)."""
    return np.array([b["distance_error"] - e["distance_error"]
                     + SEARCH_PRICES["view"] * (e["in_view"] - b["in_view"])
                     + violation_price * (b["violations"] - e["violations"])
                     + SEARCH_PRICES["early_end"] * (b["ended_early"] - e["ended_early"])
                     for e, b in zip(episodes, base, strict=True)])


def paired_signal(rules: dict) -> str:
    """Markdown: per rule and violation price, the per-episode paired gain J_base - J_rule per step (J with
    that price; linear in the episodes' metrics, so exact for full episodes), its mean, standard deviation,
    t = mean / standard error, the episodes with a gain > 0 and the episodes a 2-standard-error detection needs."""
    ref = rules["schedule (action 0)"]["episodes"]
    lines = ["| rule | violation price | paired gain per step (mean) | sd | t | gain > 0 | episodes for 2 s.e. |",
             "|---|---|---|---|---|---|---|"]
    for name, r in rules.items():
        if name == "schedule (action 0)":
            continue
        for price in SIGNAL_PRICES:
            gain = paired_gains(r["episodes"], ref, price)
            mean, sd = float(gain.mean()), float(gain.std(ddof=1))
            t = mean / (sd / np.sqrt(len(gain))) if sd > 0 else float("inf")
            need = (2 * sd / mean) ** 2 if mean != 0 else float("inf")
            lines.append(f"| {name.replace('|', '/')} | {price:g} | {mean:+.4f} | {sd:.4f} | {t:+.2f} | "
                         f"{int(np.sum(gain > 0))}/{len(gain)} | {need:.0f} |")
    return "\n".join(lines)


COMPARED = {"distance_error": "distance_error", "in_view": "in_view_fraction",
            "violations": "constraint_violation_fraction"}
"""This bench's episode metric -> the benchmark's ``episodes.csv`` column it is compared with."""


def compare_to_benchmark(result: dict, csv_path: str, label: str) -> str:
    """Markdown: per rule, the paired differences rule - ``label`` (a policy of a benchmark's ``episodes.csv`` on
    the same seeds; IQM, 95 % stratified bootstrap) of the metrics in :data:`COMPARED`."""
    import csv

    from training.evaluate import stratified_bootstrap

    with open(csv_path) as f:
        rows = {int(r["seed"]): r for r in csv.DictReader(f) if r["policy"] == label}
    missing = [s for s in result["seeds"] if s not in rows]
    if missing:
        raise ValueError(f"{csv_path} has no {label!r} episodes on seeds {missing}")
    lines = [f"| rule - {label} (IQM [95 %]) | " + " | ".join(COMPARED) + " |", "|---" * (len(COMPARED) + 1) + "|"]
    for name, r in result["rules"].items():
        cells = []
        for key, column in COMPARED.items():
            diff = np.array([e[key] - float(rows[s][column])
                             for e, s in zip(r["episodes"], result["seeds"], strict=True)])
            ci = stratified_bootstrap([diff])
            cells.append(f"{ci.point:+.3f} [{ci.low:+.3f}, {ci.high:+.3f}]" + (" *" if ci.excludes_zero() else ""))
        lines.append(f"| {name.replace('|', '/')} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def report(result: dict) -> str:
    """Markdown: per rule the means, the paired differences rule - action 0 (IQM, 95 % bootstrap, the
    benchmark's :func:`training.evaluate.stratified_bootstrap`), and whether the env's return (the reward the
    first runs optimised) ranks the rules' episodes as J does (Spearman correlation of the paired differences)."""
    from scipy.stats import spearmanr

    from training.evaluate import stratified_bootstrap

    rules = result["rules"]
    ref = rules["schedule (action 0)"]["episodes"]
    reported = (*REPORTED, "reward_sum") if "reward_sum" in ref[0] else REPORTED

    def cell(name: str) -> str:
        return name.replace("|", "\\|")  # a rule name in a table cell
    lines = ["| rule | " + " | ".join(reported) + " |", "|---" * (len(reported) + 1) + "|"]
    for name, r in rules.items():
        lines.append(f"| {cell(name)} | " + " | ".join(f"{r['mean'][k]:.3f}" for k in reported) + " |")
    lines += ["", "| rule - action 0 (IQM [95 %]) | " + " | ".join(reported) + " |",
              "|---" * (len(reported) + 1) + "|"]
    d_return, d_j = [], []
    for name, r in rules.items():
        if name == "schedule (action 0)":
            continue
        cells = []
        for k in reported:
            diff = np.array([e[k] - b[k] for e, b in zip(r["episodes"], ref, strict=True)])
            ci = stratified_bootstrap([diff])
            cells.append(f"{ci.point:+.3f} [{ci.low:+.3f}, {ci.high:+.3f}]" + (" *" if ci.excludes_zero() else ""))
            if k == "return":
                d_return += diff.tolist()
            if k == "J":
                d_j += diff.tolist()
        lines.append(f"| {cell(name)} | " + " | ".join(cells) + " |")
    if "reward_sum" in ref[0]:
        lines += ["", paired_signal(rules)]
    rho = spearmanr(d_return, d_j).statistic
    wrong = int(np.sum((np.array(d_return) > 0) & (np.array(d_j) > 0)))
    lines.append(f"\nSpearman(return change, J change) over the {len(d_j)} paired episodes: {rho:+.2f} "
                 f"(-1: the return ranks them as J does); {wrong} episodes where the return rose while J got worse.")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", default="100:116")
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--hold", type=int, default=10)
    parser.add_argument("--rules", default="", help="comma-separated subset of the rule names")
    parser.add_argument("--reward", default="env", help="the training env's reward (params.reward): env, goal, paired")
    parser.add_argument("--out", default="results/params/headroom.json")
    parser.add_argument("--report", action="store_true", help="only write --out's tables (<out>.md) from its JSON")
    parser.add_argument("--compare", default=None, metavar="EPISODES_CSV:LABEL",
                        help="with --report: also the paired differences to a benchmark policy on the same seeds")
    args = parser.parse_args(argv)
    if args.report:
        result = json.loads(Path(args.out).read_text())
        text = report(result)
        if args.compare:
            csv_path, _, label = args.compare.rpartition(":")
            text += "\n\n" + compare_to_benchmark(result, csv_path, label)
        Path(args.out).with_suffix(".md").write_text(text + "\n")
        print(text)
        return
    seeds = parse_seeds(args.seeds)
    config = ParamsConfig(enabled=True, hold=args.hold, reward=args.reward)
    space = params_action_space(config.log_scale_bound, config.offset_bound)
    rules: dict[str, Rule] = {
        "schedule (action 0)": constant([0, 0, 0, 0]),
        "distance x2": constant([0.7, 0, 0, 0]),
        "distance x0.5": constant([-0.7, 0, 0, 0]),
        "centering x2": constant([0, 0.7, 0, 0]),
        "centering x0.5": constant([0, -0.7, 0, 0]),
        "velocity x2": constant([0, 0, 0.7, 0]),
        "velocity x0.5": constant([0, 0, -0.7, 0]),
        "offset -0.2": constant([0, 0, 0, -0.2]),
        "offset +0.2": constant([0, 0, 0, 0.2]),
        "integral offset k=1": integral_offset(1.0, config.offset_bound),
        "distance gain |e|": distance_gain(1.0, config.log_scale_bound),
        "random": random_rule(space.low, space.high),
    }
    if args.rules:
        rules = {k: v for k, v in rules.items() if k in args.rules.split(",")}
    result = {"env": ENV, "seeds": seeds, "hold": args.hold, "reward": args.reward, "action_names": action_names(),
              "rules": {}}
    out = Path(args.out)
    if out.exists():  # resume: keep the rules already flown on the same seeds, hold and reward
        old = json.loads(out.read_text())
        if old["seeds"] == seeds and old["hold"] == args.hold and old.get("reward", "env") == args.reward:
            result["rules"] = old["rules"]
    for name, rule in rules.items():
        if name in result["rules"]:
            continue
        t0 = time.perf_counter()
        rows = fly(rule, seeds, config, args.threads)
        mean = {k: float(np.mean([r[k] for r in rows])) for k in rows[0]}
        result["rules"][name] = {"episodes": rows, "mean": mean, "seconds": time.perf_counter() - t0}
        print(f"{name:24s} " + " ".join(f"{k}={v:.3f}" for k, v in mean.items())
              + f" ({time.perf_counter() - t0:.0f} s)", flush=True)
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
