"""Registration of the env ids, in one place (``gymnasium/envs/__init__.py`` style)."""

from __future__ import annotations

import gymnasium as gym

ENV_ENTRY_POINT = "uav_perception_env.env:UAVPerceptionEnv"
VECTOR_ENTRY_POINT = "uav_perception_env.vector_env:UAVPerceptionVectorEnv"

# id -> (scenario name, extra kwargs)
ENV_IDS: dict[str, tuple[str, dict]] = {
    "UAVPerception/Follow-v0": ("follow", {}),
    "UAVPerception/FollowObstacles-v0": ("follow_obstacles", {}),
    "UAVPerception/TrackTrajectory-v0": ("track_trajectory", {}),
    "UAVPerception/FollowRandom-v0": ("follow_random", {"realism": "robustness"}),
    "UAVPerception/FollowObstaclesRandom-v0": ("follow_obstacles_random", {"realism": "robustness"}),
    "UAVPerception/TrackTrajectoryRandom-v0": ("track_trajectory_random", {"realism": "robustness"}),
}


def register_envs() -> None:
    """Register every id (idempotent).

    No ``max_episode_steps``: the env truncates at its scenario's duration itself, which
    stays right when ``control_period`` or ``scenario`` are changed through kwargs (a
    registered step count could not follow them).
    """
    for env_id, (scenario, kwargs) in ENV_IDS.items():
        if env_id in gym.registry:
            continue
        gym.register(
            id=env_id,
            entry_point=ENV_ENTRY_POINT,
            vector_entry_point=VECTOR_ENTRY_POINT,
            kwargs={"scenario": scenario, **kwargs},
        )
