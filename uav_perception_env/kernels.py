"""Compiled per-step kernels: rotor inputs, metrics, camera, reward (the plant's RK4 is generated,
see :mod:`~uav_perception_env.lane_integrator`).

For each block of worlds, the generated ``step_blocks`` calls :func:`prepare_worlds` (rotor limits,
the integrator's block filled), the lane integrator (eq. 4.6-4.7, RK4 at 200 Hz, SIMD across worlds)
and :func:`finish_worlds` (state read back, observation, metrics, termination, reward):
:class:`~uav_perception_env.simulator.WorldBatch` makes one compiled call per shard. The single env
and the vector env make the same calls, so they are equal step for step by construction (and by
test). The kernels are compiled serially, without numba's reference counting (``_OPTIONS``), and
release the GIL: on large batches the calling thread and a pool's threads step it together, each
claiming a few blocks at a time from one counter (:func:`claim_blocks`; a numba ``prange`` over fixed
shards measured slower than the pool).

Array layouts (B worlds, NB bodies = 1 target + L_max obstacles + 1 reference):

- ``state`` (B, n_x), see :mod:`uav_perception_env.state`.
- ``plant`` (B, PLANT_SIZE): whether the world has wind; ``wind`` (B, WIND_ROWS, 3), per axis: the
  mean force, the gusts' parameters and their phasors (rows ``WIND_*``). The plant's
  parameters (mass, gravity, J, J^-1, F_c, M_c) live in the integrator's blocks
  (:class:`~uav_perception_env.lane_integrator.LaneLayout`), written at reset.
- ``world`` (B, WORLD_SIZE): d_min, d_target, collision distance, arena box, has_reference.
- paths: ``path_t`` (B, NB, M), ``path_p``/``path_v`` (B, NB, M, 3), ``path_n`` (B, NB)
  knot counts, 0 for an absent body.
- ``config`` (CONFIG_SIZE,): rotor bounds, periods, FoV, limits, action mode.
- ``off`` (len(FIELD_NAMES),) int64: where each observation field starts
  (:meth:`~uav_perception_env.observation.ObservationLayout.offsets`, -1 if absent): the layout is
  the one place a field is defined, the kernels write at its offsets.
- ``sensor`` (SENSOR_SIZE,): camera sensing on/off and its parameters, observation noise on/off
  (:mod:`~uav_perception_env.sensing`); ``noise`` (3, n): the realism's noisy entries, their flags and stds
  (:meth:`~uav_perception_env.observation.ObservationLayout.noise_plan`).
- ``filt`` (B, F): each world's target filter and delay line; ``rng`` (B,) uint64: each world's
  random stream (:mod:`~uav_perception_env.rng`), seeded at reset.
- outputs: ``obs`` (B, n_obs) float32; ``metrics`` (METRICS_SIZE, B) and ``terms`` (REWARD_SIZE, B),
  one row per quantity (the vector env's info arrays); ``obstacle_distances`` (B, L_max);
  ``reward`` and ``termination`` (B,).
"""

from __future__ import annotations

import hashlib
import math
from pathlib import Path

import numba
import numpy as np
from numba import types
from numba.extending import intrinsic

from ._numba_cache import inlined
from .camera import cos_beta_numeric, fov_linear_residuals, in_field_of_view, point_in_camera
from .lane_integrator import LANES, block_rows
from .motion import path_state
from .observation import NOISE_FLAG, NOISE_INDEX, NOISE_STD, field_index
from .rng import gaussian_next
from .sensing import (
    F_SINCE,
    F_SLOTS,
    F_VISIBLE,
    F_X,
    KF_SCRATCH,
    S_CAMERA,
    S_LATENCY,
    S_MAX_RANGE,
    S_NOISE,
    S_Q,
    SLOT_SIZE,
    SLOT_VALID,
    dropped,
    in_view,
    kf_init,
    kf_predict,
    kf_update,
    measure,
)
from .state import GAMMA_START

# plant columns
P_HAS_WIND = 0
PLANT_SIZE = 1
# world columns
W_D_MIN, W_D_TARGET, W_COLLISION, W_ARENA_LO, W_ARENA_HI, W_HAS_REF = 0, 1, 2, 3, 6, 9
WORLD_SIZE = 10
# config entries
(C_OMEGA_MIN, C_OMEGA_MAX, C_OMEGA_DOT_MIN, C_OMEGA_DOT_MAX, C_PERIOD, C_SUBSTEPS, C_TAN_H, C_TAN_V,
 C_COS_MAX_TILT, C_MAX_SPEED, C_MAX_BODY_RATE, C_ACTION_MODE) = range(12)
CONFIG_SIZE = 12
ACTION_MODE_RATE, ACTION_MODE_ACCELERATION = 0, 1
# metrics columns
(M_IN_FOV, M_COS_BETA, M_TARGET_DIST, M_TRACK_ERR, M_MIN_OBS_DIST, M_FOV_H, M_FOV_V, M_SPEED, M_BODY_RATE,
 M_RATE_SAT, M_ACCEL_SAT, M_CLIPPED, M_EFFORT, M_COS_TILT, M_TARGET_VISIBLE, M_EST_ERR) = range(16)
METRICS_SIZE = 16
# reward terms (order of RewardWeights)
R_TRACK, R_TGT_DIST, R_IN_VIEW, R_CENTER, R_OBSTACLE, R_EFFORT, R_ALIVE, R_TERMINATION = range(8)
REWARD_SIZE = 8
# termination codes
TERM_NONE, TERM_COLLISION, TERM_CRASH, TERM_ARENA, TERM_NONFINITE = range(5)
TERMINATION_REASONS = ("", "collision", "crash", "out_of_arena", "non_finite_state")
# wind rows, one column per axis: the mean force, then NUM_GUSTS rows each of the gusts' amplitude [N], frequency
# [Hz] and phase [rad] (realism.Realism.winds), then their phasors: sin and cos of each gust's angle at the next
# substep, and of its advance per substep (written at reset, the phasor advanced by prepare_worlds)
NUM_GUSTS = 3
WIND_AMP, WIND_FREQ, WIND_PHASE, WIND_SIN, WIND_COS, WIND_STEP_SIN, WIND_STEP_COS = (
    1 + k * NUM_GUSTS for k in range(7))
WIND_PARAMETERS = WIND_SIN  # rows drawn per episode
WIND_ROWS = 1 + 7 * NUM_GUSTS
# scratch of observe_range: the filter's (sensing.KF_SCRATCH), then per world of a group of LANES the target's
# true world position and camera point
TARGET_SCRATCH = 6
SCRATCH_SIZE = KF_SCRATCH + TARGET_SCRATCH * LANES
# observation: indices into the layout's offset table (ObservationLayout.offsets), one per field
OF_POSITION, OF_QUATERNION, OF_VELOCITY, OF_BODY_RATES, OF_ROTOR_RATES = (
    field_index(n) for n in ("position", "quaternion", "velocity", "body_rates", "rotor_rates"))
OF_TARGET_REL, OF_TARGET_VEL, OF_TARGET_CAMERA, OF_TARGET_VISIBLE, OF_TARGET_SINCE = (
    field_index(n) for n in ("target_rel_position", "target_velocity", "target_camera", "target_visible",
                             "target_time_since_seen"))
OF_OBSTACLE_REL, OF_OBSTACLE_VEL, OF_OBSTACLE_MASK = (
    field_index(n) for n in ("obstacle_rel_positions", "obstacle_velocities", "obstacle_mask"))
OF_REFERENCE_REL, OF_REFERENCE_VEL, OF_HAS_REFERENCE, OF_TIME = (
    field_index(n) for n in ("reference_rel_positions", "reference_velocity", "has_reference", "time"))


@inlined
def _wind(wind, b, axis):
    """World b's wind force on ``axis`` at this substep, mean + sum_j a_j sin(2 pi f_j t + phi_j), and each gust's
    phasor advanced to the next substep: a rotation by 2 pi f_j dt (one complex multiply) in place of a ``sin``
    per gust, axis and substep (27 per control period, once the largest cost of a windy world's step)."""
    f = wind[b, 0, axis]
    for j in range(NUM_GUSTS):
        sin_now, cos_now = wind[b, WIND_SIN + j, axis], wind[b, WIND_COS + j, axis]
        sin_step, cos_step = wind[b, WIND_STEP_SIN + j, axis], wind[b, WIND_STEP_COS + j, axis]
        f += wind[b, WIND_AMP + j, axis] * sin_now
        wind[b, WIND_SIN + j, axis] = sin_now * cos_step + cos_now * sin_step
        wind[b, WIND_COS + j, axis] = cos_now * cos_step - sin_now * sin_step
    return f


@inlined
def _lane_column(b, size):
    """Block of world b in the integrator's buffer, its lane, and the index of its first row."""
    block = b // LANES
    j = b - block * LANES
    return block, j, block * size * LANES + j


@inlined
def _rotor_input(b, x, action, config, u, metrics):
    """gamma_dot u from the normalised action, with the motor's limits applied and counted.

    Rate mode: Omega_cmd in [Omega_min, Omega_max], gamma ramps to Omega_cmd^2 over the period.
    Acceleration mode: Omega_dot = a * Omega_dot_max at the start of the period (a = 0 holds the
    rates), u = 2 Omega Omega_dot, the NMPC's input gamma_dot.
    Both modes then hold Omega_dot = u / (2 Omega(t)) in bounds over the whole period: gamma_dot is
    constant, so Omega_dot peaks at the start when speeding up and at the end when slowing down
    (Omega changes by at most 180 Hz/s * T per step); and gamma is kept in [Omega_min^2, Omega_max^2].
    """
    num_rotors = action.shape[1]
    o_min = config[C_OMEGA_MIN]
    o_max = config[C_OMEGA_MAX]
    od_min = config[C_OMEGA_DOT_MIN]
    od_max = config[C_OMEGA_DOT_MAX]
    period = config[C_PERIOD]
    clipped = 0.0
    rate_sat = 0.0
    accel_sat = 0.0
    effort = 0.0
    for k in range(num_rotors):
        a = action[b, k]
        if a > 1.0:
            a = 1.0
            clipped += 1.0
        elif a < -1.0:
            a = -1.0
            clipped += 1.0
        gamma = x[GAMMA_START + k]
        omega = math.sqrt(gamma)
        if config[C_ACTION_MODE] == ACTION_MODE_RATE:
            cmd = o_min + 0.5 * (a + 1.0) * (o_max - o_min)
            uk = (cmd * cmd - gamma) / period
        else:
            od = a * od_max if a >= 0.0 else -a * od_min
            uk = 2.0 * omega * od
        # Slowing down: Omega_dot_min at the end of the period, Omega_end = s with s^2 - 2 od_min T s - gamma = 0.
        s_end = od_min * period + math.sqrt(od_min * od_min * period * period + gamma)
        u_slowest = (s_end * s_end - gamma) / period
        if uk > 2.0 * omega * od_max:  # speeding up: Omega_dot_max at the start
            uk = 2.0 * omega * od_max
            accel_sat += 1.0
        elif uk < u_slowest:
            uk = u_slowest
            accel_sat += 1.0
        gamma_end = gamma + uk * period
        if gamma_end > o_max * o_max + 1e-9:
            uk = (o_max * o_max - gamma) / period
            rate_sat += 1.0
        elif gamma_end < o_min * o_min - 1e-9:
            uk = (o_min * o_min - gamma) / period
            rate_sat += 1.0
        u[k] = uk
        od = uk / (2.0 * omega) / od_max
        effort += od * od
    metrics[M_CLIPPED, b] = clipped
    metrics[M_RATE_SAT, b] = rate_sat
    metrics[M_ACCEL_SAT, b] = accel_sat
    metrics[M_EFFORT, b] = effort / num_rotors


@inlined
def _body(b, j, t, path_t, path_p, path_v, path_n, out):
    path_state(path_t, path_p, path_v, b, j, path_n[b, j], t, out)


@inlined
def _observe(b, t, x, path_t, path_p, path_v, path_n, world, config, cam_q, cam_offset, preview, off, obs, metrics,
             obstacle_distances, body):
    """Observation row and the geometric metrics of world b (own state ``x``) at time t; the fields are
    written at their offsets ``off`` (:meth:`~uav_perception_env.observation.ObservationLayout.offsets`).

    ``cam_q``/``cam_offset`` are tuples (no array views in the hot loop). Returns the target's true
    world position and camera point (for the sensor).
    """
    num_rotors = x.shape[0] - GAMMA_START
    max_obs = obstacle_distances.shape[1]
    o = obs
    for i in range(3):
        o[b, off[OF_POSITION] + i] = x[i]
        o[b, off[OF_VELOCITY] + i] = x[7 + i]
        o[b, off[OF_BODY_RATES] + i] = x[10 + i]
    for i in range(4):
        o[b, off[OF_QUATERNION] + i] = x[3 + i]
    for k in range(num_rotors):
        o[b, off[OF_ROTOR_RATES] + k] = math.sqrt(x[GAMMA_START + k])
    # target
    _body(b, 0, t, path_t, path_p, path_v, path_n, body)
    i_tp = off[OF_TARGET_REL]
    i_tv = off[OF_TARGET_VEL]
    i_tc = off[OF_TARGET_CAMERA]
    for i in range(3):
        o[b, i_tp + i] = body[i] - x[i]
        o[b, i_tv + i] = body[3 + i]
    tx = body[0]
    ty = body[1]
    tz = body[2]
    cx, cy, cz = point_in_camera(x[0], x[1], x[2], x[3], x[4], x[5], x[6], tx, ty, tz, cam_q, cam_offset)
    o[b, i_tc] = cx
    o[b, i_tc + 1] = cy
    o[b, i_tc + 2] = cz
    tan_h = config[C_TAN_H]
    tan_v = config[C_TAN_V]
    metrics[M_IN_FOV, b] = 1.0 if in_field_of_view(cx, cy, cz, tan_h, tan_v) else 0.0
    metrics[M_COS_BETA, b] = cos_beta_numeric(cx, cy, cz)
    r_hm, r_hp, r_vm, r_vp = fov_linear_residuals(cx, cy, cz, tan_h, tan_v)
    metrics[M_FOV_H, b] = max(r_hm, r_hp)
    metrics[M_FOV_V, b] = max(r_vm, r_vp)
    dx = tx - x[0]
    dy = ty - x[1]
    dz = tz - x[2]
    metrics[M_TARGET_DIST, b] = math.sqrt(dx * dx + dy * dy + dz * dz)
    # obstacles
    i1 = off[OF_OBSTACLE_REL]
    i_vel = off[OF_OBSTACLE_VEL]
    i_mask = off[OF_OBSTACLE_MASK]
    d_min_obs = np.inf
    for l in range(max_obs):
        if path_n[b, 1 + l] > 0:
            _body(b, 1 + l, t, path_t, path_p, path_v, path_n, body)
            dx = body[0] - x[0]
            dy = body[1] - x[1]
            dz = body[2] - x[2]
            d = math.sqrt(dx * dx + dy * dy + dz * dz)
            obstacle_distances[b, l] = d
            d_min_obs = min(d_min_obs, d)
            o[b, i1 + 3 * l] = dx
            o[b, i1 + 3 * l + 1] = dy
            o[b, i1 + 3 * l + 2] = dz
            for i in range(3):
                o[b, i_vel + 3 * l + i] = body[3 + i]
            o[b, i_mask + l] = 1.0
        else:
            obstacle_distances[b, l] = np.inf
            for i in range(3):
                o[b, i1 + 3 * l + i] = 0.0
                o[b, i_vel + 3 * l + i] = 0.0
            o[b, i_mask + l] = 0.0
    metrics[M_MIN_OBS_DIST, b] = d_min_obs
    # reference ahead: evaluated once at t (tracking error, velocity, and a preview time of 0)
    i_ref = off[OF_REFERENCE_REL]
    j_ref = 1 + max_obs
    has_ref = world[b, W_HAS_REF] > 0.5
    n_prev = preview.shape[0]
    i_rv = off[OF_REFERENCE_VEL]
    if has_ref:
        _body(b, j_ref, t, path_t, path_p, path_v, path_n, body)
        rx = body[0] - x[0]
        ry = body[1] - x[1]
        rz = body[2] - x[2]
        metrics[M_TRACK_ERR, b] = math.sqrt(rx * rx + ry * ry + rz * rz)
        for i in range(3):
            o[b, i_rv + i] = body[3 + i]
        o[b, off[OF_HAS_REFERENCE]] = 1.0
        for j in range(n_prev):
            if preview[j] == 0.0:
                o[b, i_ref + 3 * j] = rx
                o[b, i_ref + 3 * j + 1] = ry
                o[b, i_ref + 3 * j + 2] = rz
            else:
                _body(b, j_ref, t + preview[j], path_t, path_p, path_v, path_n, body)
                for i in range(3):
                    o[b, i_ref + 3 * j + i] = body[i] - x[i]
    else:
        metrics[M_TRACK_ERR, b] = np.nan
        for j in range(3 * n_prev):
            o[b, i_ref + j] = 0.0
        for i in range(3):
            o[b, i_rv + i] = 0.0
        o[b, off[OF_HAS_REFERENCE]] = 0.0
    o[b, off[OF_TIME]] = t
    # kinematic limits (state constraints of section 4.1.3)
    metrics[M_SPEED, b] = math.sqrt(x[7] * x[7] + x[8] * x[8] + x[9] * x[9])
    metrics[M_BODY_RATE, b] = max(abs(x[10]), max(abs(x[11]), abs(x[12])))
    r22 = 1.0 - 2.0 * (x[4] * x[4] + x[5] * x[5])
    metrics[M_COS_TILT, b] = max(-1.0, min(1.0, r22))  # cos(tilt); the crash test compares cosines
    return tx, ty, tz, cx, cy, cz


@inlined
def _sense(b, x, tx, ty, tz, cx, cy, cz, step, config, cam_q, cam_offset, sensor, off, obs, metrics, filt, rng,
           kf):
    """Camera sensing of world b at control step ``step`` (0: reset), see :mod:`~uav_perception_env.sensing`:
    the measurement taken now enters the delay line, the filter predicts and takes the measurement
    that arrives now, and the target fields of the observation get the estimate."""
    latency = int(sensor[S_LATENCY])
    slots = latency + 1
    period = config[C_PERIOD]
    if step == 0:  # acquisition: the filter starts from one measurement, the delay line is empty
        for j in range(slots):
            filt[b, F_SLOTS + SLOT_SIZE * j + SLOT_VALID] = 0.0
        measure(rng, b, x[0], x[1], x[2], tx - x[0], ty - x[1], tz - x[2], sensor, filt, F_SLOTS)
        kf_init(b, filt, F_SLOTS, sensor)
        filt[b, F_SLOTS + SLOT_VALID] = 0.0
        filt[b, F_SINCE] = 0.0
        filt[b, F_VISIBLE] = 1.0
        since = 0.0
    else:
        slot = F_SLOTS + SLOT_SIZE * (step % slots)
        if in_view(cx, cy, cz, config[C_TAN_H], config[C_TAN_V], sensor[S_MAX_RANGE]) and not dropped(rng, b, sensor):
            measure(rng, b, x[0], x[1], x[2], tx - x[0], ty - x[1], tz - x[2], sensor, filt, slot)
        else:
            filt[b, slot + SLOT_VALID] = 0.0
        kf_predict(b, filt, period, sensor[S_Q])
        # the measurement of step - latency (its slot differs from this step's unless latency is 0)
        arriving = F_SLOTS + SLOT_SIZE * ((step - latency) % slots) if step >= latency else slot
        if step >= latency and filt[b, arriving + SLOT_VALID] > 0.5:
            kf_update(b, filt, arriving, latency * period, kf)
            filt[b, F_SINCE] = 0.0
            filt[b, F_VISIBLE] = 1.0
        else:
            filt[b, F_SINCE] += 1.0
            filt[b, F_VISIBLE] = 0.0
        since = (filt[b, F_SINCE] + latency) * period
    ex = filt[b, F_X] - x[0]
    ey = filt[b, F_X + 1] - x[1]
    ez = filt[b, F_X + 2] - x[2]
    i_tp = off[OF_TARGET_REL]
    i_tv = off[OF_TARGET_VEL]
    i_tc = off[OF_TARGET_CAMERA]
    obs[b, i_tp] = ex
    obs[b, i_tp + 1] = ey
    obs[b, i_tp + 2] = ez
    for i in range(3):
        obs[b, i_tv + i] = filt[b, F_X + 3 + i]
    hx, hy, hz = point_in_camera(x[0], x[1], x[2], x[3], x[4], x[5], x[6], filt[b, F_X], filt[b, F_X + 1],
                                 filt[b, F_X + 2], cam_q, cam_offset)
    obs[b, i_tc] = hx
    obs[b, i_tc + 1] = hy
    obs[b, i_tc + 2] = hz
    obs[b, off[OF_TARGET_VISIBLE]] = filt[b, F_VISIBLE]
    obs[b, off[OF_TARGET_SINCE]] = since
    metrics[M_TARGET_VISIBLE, b] = filt[b, F_VISIBLE]
    dx = filt[b, F_X] - tx
    dy = filt[b, F_X + 1] - ty
    dz = filt[b, F_X + 2] - tz
    metrics[M_EST_ERR, b] = math.sqrt(dx * dx + dy * dy + dz * dz)


@inlined
def _add_noise(b, noise, obs, rng):
    """Realism's observation noise on world b (:meth:`~uav_perception_env.observation.ObservationLayout.noise_plan`):
    each noisy entry, in vector order, gets std times a normal draw from the world's stream (its state kept in a
    register over the loop), unless its flag entry is 0: padding (an absent obstacle, a missing reference) is no
    measurement and stays zero."""
    state = rng[b]
    for k in range(noise.shape[1]):
        flag = int(noise[NOISE_FLAG, k])
        if flag >= 0 and obs[b, flag] < 0.5:
            continue
        g, state = gaussian_next(state)
        obs[b, int(noise[NOISE_INDEX, k])] += noise[NOISE_STD, k] * g
    rng[b] = state


@inlined
def _termination(b, x, metrics, world, config):
    # x * 0 is NaN for an inf or NaN entry and +-0 otherwise: one test instead of a branch per entry
    nonfinite = 0.0
    for i in range(x.shape[0]):
        nonfinite += x[i] * 0.0
    if nonfinite != 0.0:
        return TERM_NONFINITE
    if metrics[M_TARGET_DIST, b] < world[b, W_COLLISION] or metrics[M_MIN_OBS_DIST, b] < world[b, W_COLLISION]:
        return TERM_COLLISION
    if metrics[M_COS_TILT, b] < config[C_COS_MAX_TILT]:
        return TERM_CRASH
    for i in range(3):
        if x[i] < world[b, W_ARENA_LO + i] or x[i] > world[b, W_ARENA_HI + i]:
            return TERM_ARENA
    return TERM_NONE


@inlined
def _finite_or_zero(v):
    return v if v * 0.0 == 0.0 else 0.0


@inlined
def _reward(b, metrics, obstacle_distances, world, weights, terminated, terms):
    """The reward terms of world b (stored in ``terms``, a non-finite one as 0) and their sum."""
    target_distance = metrics[M_TARGET_DIST, b]
    track = -weights[R_TRACK] * metrics[M_TRACK_ERR, b] if world[b, W_HAS_REF] > 0.5 else 0.0
    tgt = -weights[R_TGT_DIST] * abs(target_distance - world[b, W_D_TARGET])
    view = weights[R_IN_VIEW] * metrics[M_IN_FOV, b]
    center = -weights[R_CENTER] * (1.0 - metrics[M_COS_BETA, b])
    d_min = world[b, W_D_MIN]
    prox = max(0.0, d_min - target_distance)
    for l in range(obstacle_distances.shape[1]):
        prox += max(0.0, d_min - obstacle_distances[b, l])
    obstacle = -weights[R_OBSTACLE] * prox / d_min
    effort = -weights[R_EFFORT] * metrics[M_EFFORT, b]
    alive = 0.0 if terminated else weights[R_ALIVE]
    termination = -weights[R_TERMINATION] if terminated else 0.0
    track, tgt, view, center = _finite_or_zero(track), _finite_or_zero(tgt), _finite_or_zero(view), \
        _finite_or_zero(center)
    obstacle, effort = _finite_or_zero(obstacle), _finite_or_zero(effort)
    terms[R_TRACK, b] = track
    terms[R_TGT_DIST, b] = tgt
    terms[R_IN_VIEW, b] = view
    terms[R_CENTER, b] = center
    terms[R_OBSTACLE, b] = obstacle
    terms[R_EFFORT, b] = effort
    terms[R_ALIVE, b] = alive
    terms[R_TERMINATION, b] = termination
    return track + tgt + view + center + obstacle + effort + alive + termination


def prepare_worlds_impl(lo, hi, state, action, step_index, active, plant, wind, config, metrics, lanes, fext, x, u):
    """First part of a step: the rotor input of every active world (limits applied and counted), and
    the blocks of :mod:`~uav_perception_env.lane_integrator` filled with its state, input and wind,
    for the worlds ``lo:hi`` of the batch arrays.

    World ``b`` is column ``b % LANES`` of block ``b // LANES``; an inactive world gets its state and
    a zero input, so that its column holds finite numbers (its result is not read back). The wind
    columns are written for windy worlds only (their gusts' phasors advance by one control period); the
    simulator zeroes a world's column at reset. ``x`` (n_x) and ``u`` (K) are the caller's scratch buffers
    (the kernels allocate nothing, see ``_OPTIONS``).
    """
    substeps = int(config[C_SUBSTEPS])
    nx = state.shape[1]
    num_rotors = action.shape[1]
    size = block_rows(num_rotors)
    for b in range(lo, hi):
        _, _, base = _lane_column(b, size)
        for i in range(nx):
            x[i] = state[b, i]
            lanes[base + i * LANES] = x[i]
        if active[b]:
            _rotor_input(b, x, action, config, u, metrics)
        else:
            for k in range(num_rotors):
                u[k] = 0.0
        for k in range(num_rotors):
            lanes[base + (nx + k) * LANES] = u[k]
    for b in range(lo, hi):  # the gusts in a loop of their own (see observe_range)
        if active[b] and plant[b, P_HAS_WIND] > 0.5:  # a windless world's column stays 0 (set at reset)
            block, j, _ = _lane_column(b, size)
            for s in range(substeps):
                w = (block * substeps + s) * 3 * LANES + j
                for axis in range(3):
                    fext[w + axis * LANES] = _wind(wind, b, axis)


def observe_range_impl(lo, hi, state, step_index, active, world, path_t, path_p, path_v, path_n, config, cam, preview,
                       off, sensor, noise, filt, rng, obs, metrics, obstacle_distances, x, body, scratch):
    """Observation (sensing and noise included) and metrics of the active worlds among ``lo:hi`` at their
    state and step index (step 0, a reset, starts the target filter under camera sensing); ``x`` (n_x),
    ``body`` (9) and ``scratch`` (``SCRATCH_SIZE``) are scratch.

    The one kernel the observation code is compiled into: :func:`finish_worlds` (every step) and
    :func:`observe_worlds` (reset) both call it, so a first run compiles it once.

    Per group of ``LANES`` worlds, three loops: the geometry (:func:`_observe`, the target's true position and
    camera point kept in ``scratch`` after the filter's part), the camera sensor (:func:`_sense`) or the ideal
    one's metrics, then the observation noise (:func:`_add_noise`). Each world's operations and its stream's
    draws are in the same order as in one loop (the sensor's draws, then the noise's), so the numbers are the
    same; the randomized ids' kernel measured about 3 % faster so (results/sensing/env_speed.md, "Speed, 6th
    round").
    """
    period = config[C_PERIOD]
    cam_q = (cam[0], cam[1], cam[2], cam[3])
    cam_offset = (cam[4], cam[5], cam[6])
    nx = state.shape[1]
    camera = sensor[S_CAMERA] > 0.5
    for group in range(lo, hi, LANES):
        end = min(group + LANES, hi)
        for b in range(group, end):
            if active[b]:
                for i in range(nx):
                    x[i] = state[b, i]
                tx, ty, tz, cx, cy, cz = _observe(b, step_index[b] * period, x, path_t, path_p, path_v, path_n, world,
                                                  config, cam_q, cam_offset, preview, off, obs, metrics,
                                                  obstacle_distances, body)
                if camera:
                    row = KF_SCRATCH + TARGET_SCRATCH * (b - group)
                    scratch[row], scratch[row + 1], scratch[row + 2] = tx, ty, tz
                    scratch[row + 3], scratch[row + 4], scratch[row + 5] = cx, cy, cz
                else:
                    metrics[M_TARGET_VISIBLE, b] = 1.0
                    metrics[M_EST_ERR, b] = 0.0
        if camera:
            for b in range(group, end):
                if active[b]:
                    for i in range(nx):
                        x[i] = state[b, i]
                    row = KF_SCRATCH + TARGET_SCRATCH * (b - group)
                    _sense(b, x, scratch[row], scratch[row + 1], scratch[row + 2], scratch[row + 3], scratch[row + 4],
                           scratch[row + 5], step_index[b], config, cam_q, cam_offset, sensor, off, obs, metrics, filt,
                           rng, scratch)
        if sensor[S_NOISE] > 0.5:
            for b in range(group, end):
                if active[b]:
                    _add_noise(b, noise, obs, rng)


def finish_worlds_impl(lo, hi, state, step_index, active, world, path_t, path_p, path_v, path_n, config, cam, preview,
                       weights, lanes, off, sensor, noise, filt, rng, obs, metrics, obstacle_distances, terms,
                       reward, termination, x, body, scratch):
    """Last part of a step for the active worlds among ``lo:hi``: the integrated state read back (the
    step index advanced), then :func:`observe_range` (observation, sensing, noise, metrics), then
    termination and reward; ``x`` (n_x), ``body`` (9) and ``scratch`` (``SCRATCH_SIZE``) are scratch."""
    nx = state.shape[1]
    size = block_rows(nx - GAMMA_START)
    for b in range(lo, hi):
        if active[b]:
            _, _, base = _lane_column(b, size)
            for i in range(nx):
                state[b, i] = lanes[base + i * LANES]
            step_index[b] += 1
    observe_range(lo, hi, state, step_index, active, world, path_t, path_p, path_v, path_n, config, cam, preview, off,
                  sensor, noise, filt, rng, obs, metrics, obstacle_distances, x, body, scratch)
    for b in range(lo, hi):
        if active[b]:
            for i in range(nx):
                x[i] = state[b, i]
            code = _termination(b, x, metrics, world, config)
            termination[b] = code
            reward[b] = _reward(b, metrics, obstacle_distances, world, weights, code != TERM_NONE, terms)


CLAIM_BLOCKS = 4  # blocks a thread claims at a time in ``step_blocks`` (64 worlds: a claim per ~40 us of work)


@intrinsic
def claim_blocks(typingctx, counter, count):
    """``counter[0] += count`` as one atomic operation (int64 array), returning the value before: the first
    of the ``count`` blocks this thread has claimed. The threads of a step share one counter and each claims
    blocks until they run out, so a thread that starts late (the vector env's, after drawing the autoresets)
    or is descheduled takes fewer blocks, and none waits on another's fixed half. Which thread steps a block
    changes no number: a block's worlds depend on nothing outside it."""

    def codegen(context, builder, signature, args):
        array = context.make_array(signature.args[0])(context, builder, args[0])
        value = context.cast(builder, args[1], signature.args[1], types.int64)
        return builder.atomic_rmw("add", array.data, value, "monotonic")

    if not (isinstance(counter, types.Array) and counter.dtype == types.int64 and isinstance(count, types.Integer)):
        return None
    return types.int64(counter, count), codegen


def observe_worlds_impl(state, step_index, active, world, path_t, path_p, path_v, path_n, config, cam, preview, off,
                        sensor, noise, filt, rng, obs, metrics, obstacle_distances, x, body, scratch):
    """Fill observation and metrics of the active worlds without stepping (at reset: step 0 starts the
    target filter under camera sensing): :func:`observe_range`, block by block as ``step_blocks`` calls it
    (a literal 0 as ``lo`` would type, and compile, a second specialisation of it)."""
    n = state.shape[0]
    for block in range((n + LANES - 1) // LANES):
        lo = block * LANES
        observe_range(lo, min(lo + LANES, n), state, step_index, active, world, path_t, path_p, path_v, path_n, config,
                      cam, preview, off, sensor, noise, filt, rng, obs, metrics, obstacle_distances, x, body, scratch)


def _drop_stale_cache() -> None:
    """Delete this module's numba cache when a module it compiles in has changed.

    numba invalidates a cache only when the file of the cached function itself changes, not
    when a callee (dynamics, motion, camera, geometry) does; a digest of all of them guards that.
    """
    here = Path(__file__).resolve().parent
    digest = SOURCES_DIGEST
    cache_dir = here / "__pycache__"
    stamp = cache_dir / "kernels.sources.sha256"
    try:
        if stamp.is_file() and stamp.read_text() == digest:
            return
        cache_dir.mkdir(exist_ok=True)
        for path in cache_dir.glob("kernels.*.nb[ic]"):
            path.unlink()
        stamp.write_text(digest)
    except OSError:  # read-only install: numba then caches elsewhere or not at all
        pass


_COMPILED_SOURCES = ("kernels.py", "_numba_cache.py", "lane_integrator.py", "geometry.py", "camera.py", "motion.py",
                     "state.py", "observation.py", "rng.py", "sensing.py")
SOURCES_DIGEST = hashlib.sha256(b"".join((Path(__file__).resolve().parent / name).read_bytes()
                                         for name in _COMPILED_SOURCES)).hexdigest()
"""Digest of every source compiled into the kernels (their cache, and the generated modules, key on it)."""
_drop_stale_cache()
# fastmath: only fused multiply-add (contract) and reciprocal-multiply for divisions (arcp); no nnan/ninf
# (the termination test relies on isfinite), no reassociation, so a world's numbers do not depend on the
# shard it is stepped in (tests). The helpers are inlined by LLVM (``_numba_cache.inlined``), so the hot
# loop passes no array arguments; the observation is compiled into one kernel, ``observe_range``, which the
# step and the reset both call (docs/results.md, "First run": inlined by numba instead, the kernels' cold
# compile took 295 s on the loaded 2-core machine, 82 s now).
# _nrt=False: no numba runtime, so no reference counting. With it, passing the batch arrays into the
# inlined helpers left atomic incref/decref pairs in the loop over worlds: measured 47 % of
# finish_worlds' time (perf), which took 1.03 ms for 4096 worlds against 0.46 ms without. The price is
# that the kernels may not allocate: the callers pass the scratch buffers.
_OPTIONS = {"cache": True, "nogil": True, "error_model": "numpy", "fastmath": {"contract", "arcp"}, "_nrt": False}
prepare_worlds = numba.njit(prepare_worlds_impl, **_OPTIONS)
observe_range = numba.njit(observe_range_impl, **_OPTIONS)
finish_worlds = numba.njit(finish_worlds_impl, **_OPTIONS)
observe_worlds = numba.njit(observe_worlds_impl, **_OPTIONS)
