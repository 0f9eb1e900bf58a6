"""Importing the envs and stepping one does not load CasADi (277 MB; only the NMPC and the
generation of a missing lane-integrator source need it)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import gymnasium as gym

import uav_perception_env  # noqa: F401

ROOT = Path(__file__).resolve().parents[3]


def test_stepping_an_env_leaves_casadi_unloaded():
    env = gym.make("UAVPerception/FollowObstacles-v0")  # here: generates and compiles what the child reuses
    env.reset(seed=0)
    env.step(env.action_space.sample())
    code = ("import sys, gymnasium as gym, uav_perception_env\n"
            "env = gym.make('UAVPerception/FollowObstacles-v0')\n"
            "env.reset(seed=0)\n"
            "for _ in range(3):\n"
            "    env.step(env.action_space.sample())\n"
            "print('casadi' in sys.modules)\n")
    path = os.pathsep.join(p for p in (str(ROOT), os.environ.get("PYTHONPATH", "")) if p)
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300,
                          env=dict(os.environ, PYTHONPATH=path), cwd=ROOT)
    assert done.returncode == 0, done.stderr[-2000:]
    assert done.stdout.strip() == "False"
