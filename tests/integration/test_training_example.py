"""examples/train_residual.py runs end to end on a tiny budget."""

import importlib.util
import sys
from pathlib import Path

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "train_residual.py"


def test_train_residual_example(tmp_path):
    spec = importlib.util.spec_from_file_location("train_residual_example", EXAMPLE)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up
    spec.loader.exec_module(module)
    table = module.main(["--base", "geometric", "--timesteps", "300", "--eval-seeds", "2", "--eval-max-steps", "60",
                         "--env", "UAVPerception/FollowRandom-v0", "--out", str(tmp_path / "run")])
    assert "| residual_geometric |" in table and "| geometric |" in table
    assert (tmp_path / "run" / "final_model.zip").exists() and (tmp_path / "run" / "comparison.md").exists()
