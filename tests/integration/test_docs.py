"""The code in the README's quickstart and in docs/guide.md runs as written."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


def python_blocks(path: Path) -> list[str]:
    """The ```python fenced blocks of a markdown file, in order."""
    return re.findall(r"```python\n(.*?)```", path.read_text(), flags=re.S)


@pytest.mark.slow
def test_readme_quickstart_flies_the_obstacle_scenario_without_collision(capsys):
    blocks = python_blocks(ROOT / "README.md")
    assert blocks, "README.md has no python block"
    namespace: dict = {}
    exec(compile(blocks[0], "README.md quickstart", "exec"), namespace)
    info = namespace["info"]
    assert namespace["truncated"] and not namespace["terminated"]  # the whole 12 s episode
    assert info["termination_reason"] == ""
    assert info["min_obstacle_distance"] > 0.99  # d_min = 1 m, the env's 1 % tolerance


@pytest.mark.slow
def test_guide_recipes_run_in_order(capsys):
    blocks = python_blocks(ROOT / "docs" / "guide.md")
    assert len(blocks) == 3
    namespace: dict = {}
    for i, block in enumerate(blocks):
        exec(compile(block, f"docs/guide.md block {i + 1}", "exec"), namespace)
    table = namespace["table"]
    assert set(table["policies"]) == {"hover", "nmpc"}
    # the NMPC keeps the target in view longer than hovering does on the custom scenario
    assert table["policies"]["nmpc"]["in_view_fraction"].point > table["policies"]["hover"]["in_view_fraction"].point
    assert namespace["octo"].num_rotors == 8
