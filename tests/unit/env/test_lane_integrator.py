"""The generated SIMD integrator: every lane integrates its own world exactly like the numpy RK4."""

from __future__ import annotations

import numpy as np
import pytest

from uav_perception_env import get_platform
from uav_perception_env.dynamics import rk4_step_numpy
from uav_perception_env.lane_integrator import LANES, LaneLayout, block_rows, generate_source, lane_integrator
from uav_perception_env.state import GAMMA_START, hover_state


@pytest.mark.parametrize("name", ["quad_x", "tilted_hexa"])
def test_each_lane_integrates_its_own_world_like_the_numpy_reference(name):
    """Two blocks, every column with its own mass, inertia, thrust, state, input and wind per substep."""
    rng = np.random.default_rng(3)
    nominal = get_platform(name)
    k, substeps, dt, num_blocks = nominal.num_rotors, 3, 0.005, 2
    lay = LaneLayout(k)
    lanes = np.zeros((num_blocks, lay.size, LANES))
    fext = rng.normal(0.0, 0.5, (num_blocks, substeps, 3, LANES))
    worlds = []
    for block in range(num_blocks):
        for j in range(LANES):
            plant = nominal.with_changes(mass=nominal.mass * rng.uniform(0.8, 1.2),
                                         inertia=nominal.inertia * rng.uniform(0.8, 1.2),
                                         thrust_coefficient=nominal.thrust_coefficient * rng.uniform(0.9, 1.1))
            x = hover_state(plant, rng.normal(size=3), rng.uniform(-np.pi, np.pi))
            x[7:13] = rng.normal(0.0, 0.5, 6)  # velocity and body rate
            x[GAMMA_START:] *= rng.uniform(0.8, 1.2, k)
            u = rng.normal(0.0, 2000.0, k)
            col = lanes[block, :, j]
            col[:lay.nx], col[lay.u:lay.mass] = x, u
            col[lay.mass], col[lay.gravity] = plant.mass, plant.gravity
            col[lay.inertia:lay.inertia_inv] = plant.inertia.ravel()
            col[lay.inertia_inv:lay.force_matrix] = plant.inertia_inv.ravel()
            col[lay.force_matrix:lay.torque_matrix] = plant.force_matrix.ravel()
            col[lay.torque_matrix:] = plant.torque_matrix.ravel()
            worlds.append((block, j, plant, x, u))
    flat = lanes.reshape(-1)
    lane_integrator(k).integrate_lanes(flat, fext.reshape(-1), dt, substeps, num_blocks)
    for block, j, plant, x, u in worlds:
        for s in range(substeps):
            x = rk4_step_numpy(plant, x, u, dt, fext[block, s, :, j])
        np.testing.assert_allclose(lanes[block, :lay.nx, j], x, rtol=1e-12, atol=1e-12)
        np.testing.assert_array_equal(lanes[block, lay.u:lay.mass, j], u)  # inputs and parameters untouched


def test_block_layout_rows_are_contiguous_and_complete():
    for k in (4, 6, 8):
        lay = LaneLayout(k)
        rows = [0, lay.u, lay.mass, lay.gravity, lay.inertia, lay.inertia_inv, lay.force_matrix, lay.torque_matrix,
                lay.size]
        assert np.diff(rows).tolist() == [13 + k, k, 1, 1, 9, 9, 3 * k, 3 * k]
        assert lay.size == block_rows(k)


def test_generated_source_is_straight_line_arithmetic():
    """One loop nest over blocks, substeps and lanes; inside only +, -, *, /, sqrt (no calls that
    would keep LLVM from vectorising the lane loop)."""
    source = generate_source(4)
    body = source.split("for j in range(")[1]
    assert "math.sqrt(" in body
    for word in ("for ", "if ", "while ", "np."):
        assert word not in body.split("\n", 1)[1]


def test_generated_source_assigns_every_name_once():
    """One name per value (CasADi reuses its work slots): numba's SSA pass then has nothing to rename,
    and every name is defined before it is read."""
    body = generate_source(4).split("for j in range(")[1].split("\n")[1:]
    targets = [line.split(" = ", 1)[0].strip() for line in body if " = " in line]
    names = [t for t in targets if not t.startswith("lanes[")]
    assert len(names) > 500 and len(names) == len(set(names))
    defined: set[str] = set()
    for line in body:
        if " = " not in line:
            continue
        target, value = (part.strip() for part in line.split(" = ", 1))
        for word in value.replace("(", " ").replace(")", " ").split():
            if word.startswith("w") and word[1:].isdigit():
                assert word in defined, line
        if not target.startswith("lanes["):
            defined.add(target)
    assert sum(t.startswith("lanes[") for t in targets) == LaneLayout(4).nx
