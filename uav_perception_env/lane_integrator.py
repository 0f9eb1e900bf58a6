"""The plant's RK4 substep (eq. 4.6-4.7) over blocks of worlds, generated from :func:`multirotor_rhs`.

A scalar kernel integrates one world at a time and leaves the CPU's vector units idle. Here the
same model is traced once with CasADi SX symbols (as the NMPC does, ``controllers.model``): one
RK4 substep with the input held, then the quaternion renormalisation. The expression graph is
emitted as straight-line numba source over ``LANES`` worlds side by side, which LLVM compiles to
SIMD code (measured: 62 ns per world and control period of 3 substeps for the quad on AVX-512,
against 360 ns for the scalar RK4).

Block layout (one block = ``LANES`` worlds, C order, flat ``float64`` buffers):

- ``lanes`` (num_blocks, ``LaneLayout.size``, LANES): per world a column of the state x (n_x rows),
  the input gamma_dot u (K), then the parameters mass, gravity, J and J^-1 (row-major, 9 each),
  F_c and M_c (row-major, 3K each).
- ``fext`` (num_blocks, substeps, 3, LANES): the world-frame external force of each substep.

The state rows are updated in place, ``substeps`` times. The generated module also holds
``step_blocks`` (:func:`generate_step_source`), the simulator's one compiled call per shard. Its
source depends on K, on the sources it is generated from and on the kernels' sources; it is written
to a file named by a digest of those (:func:`source_key`), so numba's ``cache=True`` applies and a
changed model or kernel gives a new file. CasADi is imported only to generate a missing file: an
env whose file exists never loads it.
"""

from __future__ import annotations

import hashlib
import importlib.util
import sys
import tempfile
import threading
from dataclasses import dataclass, field
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from numba.extending import register_jitable

from .dynamics import multirotor_rhs
from .state import GAMMA_START, state_size

if TYPE_CHECKING:
    import casadi as ca

LANES = 16
"""Worlds per block: the compiled loop runs 2 AVX-512 vectors of 8 doubles per operation (8 lanes,
one vector, measured 3.5x slower: LLVM then keeps the loop scalar)."""

NUMBA_OPTIONS = "cache=True, nogil=True, error_model='numpy', fastmath={'contract', 'arcp'}"

_GENERATOR_SOURCES = ("lane_integrator.py", "dynamics.py", "geometry.py", "state.py")
"""The modules the generated source is traced from (with the kernels' digest and CasADi's version, its key)."""


def _operators():
    """numba text of CasADi's binary and unary operations (CasADi imported here, on generation only)."""
    import casadi as ca

    binary = {ca.OP_ADD: "{} + {}", ca.OP_SUB: "{} - {}", ca.OP_MUL: "{} * {}", ca.OP_DIV: "{} / {}"}
    unary = {ca.OP_NEG: "-{}", ca.OP_SQ: "{0} * {0}", ca.OP_TWICE: "2.0 * {}", ca.OP_SQRT: "math.sqrt({})",
             ca.OP_INV: "1.0 / {}", ca.OP_ASSIGN: "{}"}
    return ca, binary, unary


@register_jitable
def block_rows(num_rotors):
    """Rows of one block: x (13 + K), u (K), mass, gravity, J, J^-1 (9 each), F_c, M_c (3K each)."""
    return GAMMA_START + num_rotors + num_rotors + 2 + 18 + 6 * num_rotors


@dataclass(frozen=True)
class LaneLayout:
    """Row offsets of one block of ``lanes`` for K rotors (see the module docstring): the state
    takes rows ``0:nx``, every other field is the first row of its part, ``size`` the block's rows."""

    num_rotors: int
    nx: int = field(init=False)
    u: int = field(init=False)
    mass: int = field(init=False)
    gravity: int = field(init=False)
    inertia: int = field(init=False)
    inertia_inv: int = field(init=False)
    force_matrix: int = field(init=False)
    torque_matrix: int = field(init=False)
    size: int = field(init=False)

    def __post_init__(self) -> None:
        k = self.num_rotors
        sizes = {"nx": state_size(k), "u": k, "mass": 1, "gravity": 1, "inertia": 9, "inertia_inv": 9,
                 "force_matrix": 3 * k, "torque_matrix": 3 * k}
        row = 0
        for name, rows in sizes.items():
            object.__setattr__(self, name, row if name != "nx" else rows)
            row += rows
        object.__setattr__(self, "size", block_rows(k))
        if row != self.size:
            raise AssertionError(f"lane layout of {row} rows against block_rows = {self.size}")


def substep_function(num_rotors: int) -> ca.Function:
    """``F(x, u, mass, gravity, J, J_inv, F_c, M_c, f_ext, dt) -> x_next``: one RK4 substep of
    :func:`multirotor_rhs` with u held, then q / ||q|| (the simulator's integration, section 5.1)."""
    import casadi as ca

    k, nx = num_rotors, state_size(num_rotors)
    x, u = ca.SX.sym("x", nx), ca.SX.sym("u", k)
    mass, gravity = ca.SX.sym("mass"), ca.SX.sym("gravity")
    inertia, inertia_inv = ca.SX.sym("J", 9), ca.SX.sym("J_inv", 9)
    force, torque = ca.SX.sym("F_c", 3 * k), ca.SX.sym("M_c", 3 * k)
    f_ext, dt = ca.SX.sym("f_ext", 3), ca.SX.sym("dt")

    def matrix(sym, cols):
        return np.array([[sym[cols * i + j] for j in range(cols)] for i in range(3)], dtype=object)

    args = ([u[i] for i in range(k)], mass, gravity, matrix(inertia, 3), matrix(inertia_inv, 3), matrix(force, k),
            matrix(torque, k), [f_ext[i] for i in range(3)])

    def rhs(state):
        out = [None] * nx
        multirotor_rhs(out, state, *args)
        return out

    x0 = [x[i] for i in range(nx)]
    k1 = rhs(x0)
    k2 = rhs([x0[i] + 0.5 * dt * k1[i] for i in range(nx)])
    k3 = rhs([x0[i] + 0.5 * dt * k2[i] for i in range(nx)])
    k4 = rhs([x0[i] + dt * k3[i] for i in range(nx)])
    x1 = [x0[i] + dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]) for i in range(nx)]
    norm = ca.sqrt(x1[3] * x1[3] + x1[4] * x1[4] + x1[5] * x1[5] + x1[6] * x1[6])
    x1 = x1[:3] + [x1[i] / norm for i in range(3, 7)] + x1[7:]
    return ca.Function("substep", [x, u, mass, gravity, inertia, inertia_inv, force, torque, f_ext, dt],
                       [ca.vertcat(*x1)])


def generate_source(num_rotors: int) -> str:
    """numba source of ``integrate_lanes(lanes, fext, dt, substeps, num_blocks)`` for K rotors:
    ``substeps`` RK4 substeps of length ``dt`` for the first ``num_blocks`` blocks of the buffers.

    The block index runs from 0, so numba can prove every index non-negative and drops its
    wraparound test (with a loop from a variable start, the loop ran 3.6x slower: it was no longer
    vectorised).

    Every CasADi instruction becomes one scalar statement inside a loop over the ``LANES`` worlds
    of a block, assigning a name of its own (CasADi reuses its work slots; one name per slot made
    numba's SSA reconstruction rename ~1000 redefinitions, seconds of a cold compile); the loads of
    a lane all precede its stores, so the state is updated in place.
    """
    ca, binary, unary = _operators()
    f = substep_function(num_rotors)
    layout = LaneLayout(num_rotors)
    offsets = [0, layout.u, layout.mass, layout.gravity, layout.inertia, layout.inertia_inv, layout.force_matrix,
               layout.torque_matrix]
    i_fext, i_dt = len(offsets), len(offsets) + 1
    body: list[str] = []
    stores: list[str] = []
    slot: dict[int, str] = {}  # CasADi work slot -> the name of the value it holds now
    for n in range(f.n_instructions()):
        op, a, o = f.instruction_id(n), f.instruction_input(n), f.instruction_output(n)
        name = f"w{n}"
        if op == ca.OP_INPUT:
            if a[0] == i_dt:
                value = "dt"
            elif a[0] == i_fext:
                value = f"fext[wind + {a[1] * LANES} + j]"
            else:
                value = f"lanes[base + {(offsets[a[0]] + a[1]) * LANES} + j]"
        elif op == ca.OP_OUTPUT:  # stored after every load
            stores.append(f"lanes[base + {o[1] * LANES} + j] = {slot[a[0]]}")
            continue
        elif op == ca.OP_CONST:
            value = repr(float(f.instruction_constant(n)))
        elif op in binary:
            value = binary[op].format(slot[a[0]], slot[a[1]])
        elif op in unary:
            value = unary[op].format(slot[a[0]])
        else:
            raise ValueError(f"the lane integrator translates +, -, *, / and sqrt; the model's CasADi graph uses "
                             f"operation code {op} (see casadi.OP_*)")
        body.append(f"{name} = {value}")
        slot[o[0]] = name
    indent = " " * 16
    lines = [
        f'"""Generated by uav_perception_env.lane_integrator for K = {num_rotors}, LANES = {LANES}. Do not edit."""',
        "import math",
        "",
        "import numba",
        "",
        "",
        f"@numba.njit({NUMBA_OPTIONS})",
        "def integrate_lanes(lanes, fext, dt, substeps, num_blocks):",
        "    for block in range(num_blocks):",
        f"        base = block * {layout.size * LANES}",
        "        for s in range(substeps):",
        f"            wind = (block * substeps + s) * {3 * LANES}",
        f"            for j in range({LANES}):",
        *(indent + line for line in body + stores),
    ]
    return "\n".join(lines) + "\n"


def generate_step_source(num_rotors: int, kernels_digest: str) -> str:
    """:func:`generate_source` plus ``step_blocks``, one compiled call that steps blocks up to ``block_hi``,
    claimed from a counter the step's threads share (``kernels.claim_blocks``): per block,
    ``kernels.prepare_worlds``, ``integrate_lanes`` and ``kernels.finish_worlds``.

    One call per shard instead of three (each a GIL hand-over between the shard threads), and a
    block's columns stay in the L1 cache from the rotor inputs to the reward. ``kernels_digest``
    (the digest of the kernels' sources) is part of the text, so that a changed kernel is a new
    file and numba's cache of this one, which holds the kernels' code, is never stale.
    """
    rows = LaneLayout(num_rotors).size * LANES
    driver = f'''

from uav_perception_env.kernels import (  # noqa: E402
    C_PERIOD,
    C_SUBSTEPS,
    CLAIM_BLOCKS,
    claim_blocks,
    finish_worlds,
    prepare_worlds,
)

KERNELS_DIGEST = "{kernels_digest}"


@numba.njit({NUMBA_OPTIONS}, _nrt=False)
def step_blocks(claim, block_hi, state, action, step_index, active, plant, wind, world, path_t, path_p, path_v,
                path_n, config, cam, preview, weights, lanes, fext, off, sensor, noise, filt, rng, obs, metrics,
                obstacle_distances, terms, reward, termination, x, u, body, kf):
    substeps = int(config[C_SUBSTEPS])
    dt = config[C_PERIOD] / substeps
    wind_rows = substeps * {3 * LANES}
    while True:  # CLAIM_BLOCKS blocks at a time from claim[0] (the counter the step's threads share), below block_hi
        first = claim_blocks(claim, CLAIM_BLOCKS)
        if first >= block_hi:
            break
        for block in range(first, min(first + CLAIM_BLOCKS, block_hi)):
            lo = block * {LANES}
            hi = min(lo + {LANES}, state.shape[0])
            prepare_worlds(lo, hi, state, action, step_index, active, plant, wind, config, metrics, lanes, fext, x, u)
            integrate_lanes(lanes[block * {rows}:(block + 1) * {rows}],
                            fext[block * wind_rows:(block + 1) * wind_rows], dt, substeps, 1)
            finish_worlds(lo, hi, state, step_index, active, world, path_t, path_p, path_v, path_n, config, cam,
                          preview, weights, lanes, off, sensor, noise, filt, rng, obs, metrics, obstacle_distances,
                          terms, reward, termination, x, body, kf)
'''
    return generate_source(num_rotors) + driver


_compiled: dict[int, object] = {}
_lock = threading.Lock()


def _source_dir() -> Path:
    here = Path(__file__).resolve().parent / "__pycache__"
    try:
        here.mkdir(exist_ok=True)
        probe = here / ".write-test"
        probe.touch()
        probe.unlink()
        return here
    except OSError:  # read-only install
        fallback = Path(tempfile.gettempdir()) / "uav_perception_env"
        fallback.mkdir(exist_ok=True)
        return fallback


def source_key(num_rotors: int, kernels_digest: str) -> str:
    """Digest of everything :func:`generate_step_source` reads: K, the kernels' digest, the sources it
    traces (``_GENERATOR_SOURCES``) and CasADi's version (its graph's instruction order)."""
    try:
        casadi_version = version("casadi")
    except PackageNotFoundError:  # a source build of CasADi without metadata: its module knows
        import casadi

        casadi_version = casadi.__version__
    here = Path(__file__).resolve().parent
    text = b"".join((here / name).read_bytes() for name in _GENERATOR_SOURCES)
    key = f"{num_rotors}:{kernels_digest}:{casadi_version}:".encode() + text
    return hashlib.sha256(key).hexdigest()[:16]


def lane_integrator(num_rotors: int):
    """The generated module for K rotors (imported once per process): ``integrate_lanes`` and
    ``step_blocks``; its source is generated (CasADi imported) only when its file is missing."""
    from . import kernels

    with _lock:
        if num_rotors not in _compiled:
            name = f"lane_integrator_k{num_rotors}_{source_key(num_rotors, kernels.SOURCES_DIGEST)}"
            path = _source_dir() / f"{name}.py"
            if not path.exists():
                tmp = path.with_suffix(f".{threading.get_ident()}.tmp")
                tmp.write_text(generate_step_source(num_rotors, kernels.SOURCES_DIGEST))
                tmp.replace(path)
            spec = importlib.util.spec_from_file_location(name, path)
            module = importlib.util.module_from_spec(spec)
            sys.modules[name] = module  # numba's cache re-imports the module by name when it loads
            spec.loader.exec_module(module)
            _compiled[num_rotors] = module
        return _compiled[num_rotors]
