"""The per-step glue of the RTI NMPC in compiled C (``controllers/rti_glue.c``): a step is a few foreign calls.

Between the compiled linearisation and the QP solver, a control step used to run ~15 small Python
functions (observation to x_0, the stage parameters, the QP step on the guess, the shift with its
model step, the envelope checks), each a handful of numpy calls of 2-10 us; together ~1 ms, held
under the GIL. Here each of them is one ctypes call on buffers bound once, computing the same
floating-point operations in the same order (``-ffp-contract=off``), so the closed loop is the
one of the numpy code to the bit (``tests/unit/controllers/test_glue.py``):

- :meth:`ObservationGlue.observe`: x_0 (:meth:`ObservationLayout.own_state`) and the
  constant-velocity parameters p_0..p_N (:func:`controllers.prediction.horizon_parameters`'s affine
  part) straight into the solver's parameter buffer;
- :meth:`ObservationGlue.peaks`: max |v_j|, max |omega_j| and min cos(tilt) of the plan or of x_0
  (:class:`~controllers.plan_check.Envelope` turns them into its verdict);
- :meth:`StepGlue.apply`: the QP solution's finiteness, max |z| and the full step on the guess
  (:meth:`StageQP.deltas`);
- :meth:`StepGlue.shift`: the guess shifted with x_N from the compiled model step (:meth:`RTISolver.shift`);
- :meth:`StepGlue.step`: a whole RTI step's compiled part (the linearisation, the finiteness checks, x_0's row, the
  Riccati QP, the acceptance and :meth:`StepGlue.apply`) in one call, the GIL released throughout
  (:meth:`RTISolver.step <controllers.rti.RTISolver.step>`; docs/nmpc.md, "Batch speed, ninth round");
- :class:`ActionGlue`: u_0 to the env's normalised action (:meth:`NMPCPolicy._action <controllers.policy.NMPCPolicy>`).

The numpy code stays: it is the path without a C compiler and for the cases the C does not cover
(the scenario's known paths, a reference trajectory), and the reference the tests compare with.
"""

from __future__ import annotations

import ctypes
import functools
from pathlib import Path

import numpy as np

from uav_perception_env.observation import ObservationLayout
from uav_perception_env.platform import Platform
from uav_perception_env.simulator import ACTION_MODES
from uav_perception_env.state import GAMMA_START, QUAT, RATE, VEL

from .build import cache_key, cpu_identity, shared_library
from .codegen import NativeFunction
from .model import MODEL_ERROR_SIZE
from .ocp import ParameterLayout
from .prediction import PARKED_DISTANCE
from .qp_structure import StageQP

SOURCE = Path(__file__).with_name("rti_glue.c")
SOURCE_TEXT = SOURCE.read_text()  # the source the bindings below were written for (see controllers.riccati)
# -ffp-contract=off: a*b + c is two roundings, as numpy computes it (the bit-identity with the numpy code)
FLAGS = ("-O2", "-march=native", "-ffp-contract=off", "-fno-math-errno")
STATE_FIELDS = ("position", "quaternion", "velocity", "body_rates", "rotor_rates")
PARAMETER_FIELDS = ("position", "target_rel_position", "target_velocity", "obstacle_rel_positions",
                    "obstacle_velocities", "obstacle_mask")
_d = ctypes.POINTER(ctypes.c_double)

if (QUAT.start, VEL.start, RATE.start, GAMMA_START) != (3, 7, 10, 13):  # the C source's QUAT0, VEL0, RATE0, GAMMA0
    raise ImportError("controllers/rti_glue.c's state offsets no longer match uav_perception_env.state")


@functools.cache
def glue_library() -> ctypes.CDLL:
    """The glue compiled with gcc (cached; the key is the source as imported, flags and CPU identity) and loaded."""

    def write_source(tmp: Path) -> Path:
        path = tmp / SOURCE.name
        path.write_text(SOURCE_TEXT)
        return path

    lib = shared_library("rti_glue", cache_key(SOURCE_TEXT, repr(FLAGS), cpu_identity()), write_source, FLAGS)
    for name in ("glue_apply", "glue_shift", "glue_peaks", "glue_action", "glue_step"):  # glue_observe: void
        getattr(lib, name).restype = ctypes.c_int
    lib.glue_np_sum.restype = ctypes.c_double
    lib.glue_np_sum.argtypes = [_d, ctypes.c_longlong]
    lib.glue_format_e2.restype = None
    return lib


def numpy_sum(a: np.ndarray) -> float:
    """The glue's ``np.add.reduce`` of a C-contiguous float64 array (its finiteness checks; equal to numpy's to the
    bit, ``tests/unit/controllers/test_glue.py``)."""
    if a.size < 1:
        raise ValueError("numpy_sum needs at least one entry")
    return float(glue_library().glue_np_sum(_ptr(a), a.size))


def format_e2(value: float) -> str:
    """The glue's ``f"{value:.2e}"`` (C's printf, "nan" for any NaN): equal to Python's, ``tests/unit/controllers/
    test_glue.py``."""
    text = ctypes.create_string_buffer(32)
    glue_library().glue_format_e2(ctypes.c_double(value), text)
    return text.value.decode()


def _ptr(a: np.ndarray) -> ctypes._Pointer:
    if a.dtype != np.float64 or not a.flags.c_contiguous:
        raise ValueError("glue buffers must be C-contiguous float64")
    return a.ctypes.data_as(_d)


def _table(*arrays: np.ndarray | None) -> ctypes.Array:
    """The data pointers of ``arrays`` (float64 checked by :func:`_ptr`, int64 as they are; ``None``: NULL) in a C array
    of ``void *``: a glue function's pointer table."""
    vp = ctypes.c_void_p
    address = [None if a is None else a.ctypes.data if a.dtype == np.int64 else ctypes.cast(_ptr(a), vp).value
               for a in arrays]
    return (vp * len(address))(*address)


def _bound(fun: ctypes._CFuncPtr, table: ctypes.Array, sizes: np.ndarray, *rest: object) -> functools.partial:
    """``fun(table, sizes, *rest)`` bound once (the tables kept alive by the call object)."""
    call = functools.partial(fun, table, ctypes.c_void_p(sizes.ctypes.data), *rest)
    call.keep = (table, sizes)  # type: ignore[attr-defined]
    return call


def _offsets(layout: ObservationLayout, names: tuple[str, ...]) -> np.ndarray:
    return np.array([layout.slices[name].start for name in names], dtype=np.int64)


class ObservationGlue:
    """x_0 and the constant-velocity stage parameters from an observation; the envelope peaks of the plan and x_0.

    ``ps`` (N + 1, n_p) is the solver's parameter buffer, written in place; ``xs[plan_from:]`` the plan the
    envelope check reads. x_0 is a buffer of this object, overwritten by the next observation.
    """

    def __init__(self, layout: ObservationLayout, params: ParameterLayout, horizon: int, dt: float,
                 ps: np.ndarray, xs: np.ndarray, plan_from: int) -> None:
        if ps.shape != (horizon + 1, params.size) or xs.ndim != 2 or xs.shape[0] != horizon + 1:
            raise ValueError(f"ObservationGlue: ps and xs must have shapes ({horizon + 1}, {params.size}) and "
                             f"({horizon + 1}, n_x) (got {ps.shape}, {xs.shape})")
        if not 0 <= plan_from <= horizon:
            raise ValueError(f"ObservationGlue: plan_from must be in [0, {horizon}] (got {plan_from})")
        lib = glue_library()
        self.obs = np.zeros(layout.size)  # the observation as float64 (np.asarray(obs, float64) of unpack)
        self.x0 = np.zeros(GAMMA_START + layout.num_rotors)
        self.model_error = np.zeros(MODEL_ERROR_SIZE)
        self._scalars = np.array([dt, 0.0, 0.0, PARKED_DISTANCE])  # dt, d_target, d_min, parked distance
        self._scratch = np.zeros(2 * params.size)
        self._peaks = np.zeros(3)
        self._has_reference = layout.slices["has_reference"].start
        columns = np.array([params.target_position.start, params.target_velocity.start, params.obstacles.start,
                            params.reference_position.start, params.target_distance, params.d_min,
                            params.model_error.start], dtype=np.int64)
        state_offsets, obs_offsets = _offsets(layout, STATE_FIELDS), _offsets(layout, PARAMETER_FIELDS)
        self._keep = (ps, xs, columns, state_offsets, obs_offsets)
        scratch = self._scratch[params.size:]
        # one pointer table and one size table per variant (glue_observe's p and n)
        self._observe = {}
        for parameters, model_error in ((False, False), (True, False), (True, True)):  # -> the bound call
            table = _table(self.obs, state_offsets, self.x0, obs_offsets, columns, self._scalars,
                           self.model_error if model_error else None, self._scratch, scratch, ps)
            sizes = np.array([layout.num_rotors, int(parameters), layout.max_obstacles, params.num_obstacles,
                              MODEL_ERROR_SIZE, params.size, horizon], dtype=np.int64)
            self._observe[parameters, model_error] = _bound(lib.glue_observe, table, sizes)
        self._load = functools.partial(lib.glue_load, _ptr(self.obs), ctypes.c_longlong(layout.size),
                                       ctypes.c_longlong(self._has_reference))
        self.finite = False  # whether the loaded observation is finite (np.add.reduce's verdict)
        nx = xs.shape[1]
        self._peaks_plan = functools.partial(lib.glue_peaks, horizon + 1 - plan_from, nx, _ptr(xs[plan_from:]),
                                             _ptr(self._peaks))
        self._peaks_state = functools.partial(lib.glue_peaks, 1, nx, _ptr(self.x0), _ptr(self._peaks))

    def load(self, observation: np.ndarray) -> bool:
        """Take one observation (obs_dim,); whether it carries a reference preview (the numpy parameters then).
        :attr:`finite`: whether it is finite, ``np.isfinite(np.add.reduce(observation, dtype=np.float64))``."""
        if observation.shape != self.obs.shape:
            raise ValueError(f"observation must have shape {self.obs.shape} (got {observation.shape})")
        np.copyto(self.obs, observation)
        flags = self._load()
        self.finite = bool(flags & 1)
        return flags > 1

    def observe(self, parameters: bool, d_target: float = 0.0, d_min: float = 0.0,
                model_error: np.ndarray | None = None) -> np.ndarray:
        """x_0 of the loaded observation (:meth:`ObservationLayout.own_state`) and, where ``parameters``, p_0..p_N
        into ``ps``: :func:`~controllers.prediction.horizon_parameters` at constant velocity without a reference."""
        s = self._scalars
        s[1], s[2] = d_target, d_min
        if model_error is not None:
            np.copyto(self.model_error, model_error)
        self._observe[parameters, parameters and model_error is not None]()
        return self.x0

    def _verdict(self, finite: int) -> tuple[float, float, float] | None:
        p = self._peaks
        return (float(p[0]), float(p[1]), float(p[2])) if finite else None

    def plan_peaks(self) -> tuple[float, float, float] | None:
        """(max |v_j|, max |omega_j|, min cos tilt) of xs[plan_from:] (``None`` if an entry is not finite), the
        input of :meth:`~controllers.plan_check.Envelope.verdict`."""
        return self._verdict(self._peaks_plan())

    def state_peaks(self) -> tuple[float, float, float] | None:
        """The same for x_0."""
        return self._verdict(self._peaks_state())


class StepGlue:
    """The QP step on the guess and the shift of one :class:`~controllers.rti.RTISolver`, on its buffers."""

    def __init__(self, qp: StageQP, parts: tuple[np.ndarray, ...], xs: np.ndarray,
                 ws: np.ndarray, ps: np.ndarray, model: NativeFunction, model_in: list[np.ndarray],
                 model_out: np.ndarray) -> None:
        lib = glue_library()
        n, nx, nu, ns = qp.N, qp.nx, qp.nu, qp.ns
        if xs.shape != (n + 1, nx) or ws.shape != (n, nu + ns) or ps.shape[0] != n + 1:
            raise ValueError("StepGlue: xs, ws, ps must be (N + 1, n_x), (N, n_w), (N + 1, n_p)")
        self._norm = np.zeros(1)
        self._keep = (qp, parts, xs, ws, ps, model, model_in, model_out)
        self._scales = (qp.scale_x, np.ascontiguousarray(qp.scale_u), np.ascontiguousarray(qp.scale_s))
        call = functools.partial(lib.glue_apply, n, nx, nu, ns, *(_ptr(a) for a in parts),
                                 *(_ptr(s) for s in self._scales), _ptr(xs), _ptr(ws), _ptr(self._norm))
        self._apply = functools.partial(call, 1)
        self._check = functools.partial(call, 0)
        vp = ctypes.c_void_p
        arg, res, iw, w, _ = model._call
        table = _table(xs, ws, ps, None, None, None, None, None, *model_in, model_out)
        table[3:8] = [ctypes.cast(model._fun, vp).value, ctypes.addressof(arg), ctypes.addressof(res),
                      ctypes.cast(iw, vp).value, ctypes.cast(w, vp).value]
        self._shift = _bound(lib.glue_shift, table, np.array([n, nx, nu + ns, ps.shape[1]], dtype=np.int64))
        self._step: functools.partial | None = None
        self._action: ActionGlue | None = None
        # glue_step's out: the accept threshold, then status, finite, accepted, 5 times, the policy's outputs (9-17)
        self.step_out = np.zeros(18)
        self.step_values: list[float] = self.step_out.tolist()  # step_out as Python floats, after each step

    def bind_step(self, linearization: NativeFunction, check: np.ndarray, qp_entry: tuple, solved: np.ndarray,
                  usable: np.ndarray, accept: float) -> None:
        """Bind :meth:`step`: ``linearization`` the compiled stage QP (bound to ``qp``'s arrays and the guess),
        ``check`` its checksum outputs (N + 1), ``qp_entry`` the Riccati solver's bound call
        (:attr:`~controllers.riccati.RiccatiBackend.c_entry`, writing the solution into ``parts``), ``solved`` and
        ``usable`` (one flag per return code) its statuses that count as solved and as usable, and ``accept`` the
        largest primal residual of a usable solution that is applied (``RTIOptions.accept_primal_residual``)."""
        qp, parts, xs, ws = self._keep[:4]
        vp = ctypes.c_void_p
        func, settings, pointers, info = qp_entry
        if len(pointers) != 26 or info.shape != (8,) or len(solved) != len(usable) or check.ndim != 1:
            raise ValueError("StepGlue.bind_step: the QP call must bind 26 buffers and an info of 8, one solved and "
                             "one usable flag per code, and a 1-D check")
        self.x0 = np.zeros(qp.nx)
        flags = np.array([solved, usable], dtype=np.int32)
        sizes = np.array([qp.N, qp.nx, qp.nu, qp.ns, flags.shape[1], check.size, -1, 0, 0], dtype=np.int64)
        qp_args = (vp * 27)(ctypes.addressof(settings), *(ctypes.cast(a, vp).value for a in pointers))
        arg, res, iw, w, _ = linearization._call
        address = [ctypes.cast(linearization._fun, vp).value, ctypes.addressof(arg), ctypes.addressof(res),
                   ctypes.cast(iw, vp).value, ctypes.cast(w, vp).value]
        address += [ctypes.cast(_ptr(a), vp).value for a in (check, self.x0, xs, qp.scale_x, qp.x0)]
        address += [ctypes.cast(func, vp).value, ctypes.addressof(qp_args), ctypes.cast(_ptr(info), vp).value,
                    flags[0].ctypes.data, flags[1].ctypes.data]
        address += [ctypes.cast(_ptr(a), vp).value for a in (*parts, *self._scales[1:], ws, self._norm)]
        self._mu_text = ctypes.create_string_buffer(32)
        table = (vp * (len(address) + 3))(*address)  # + the action's constants and output (bind_outputs), mu's text
        table[len(address) + 2] = ctypes.addressof(self._mu_text)
        self.step_out[0] = accept
        self._step_keep = (linearization, check, qp_entry, flags, qp_args)
        self._step = _bound(glue_library().glue_step, table, sizes, _ptr(self.step_out))

    def bind_outputs(self, plan_from: int, action: ActionGlue | None = None, x0: np.ndarray | None = None) -> None:
        """Have :meth:`step` also compute the policy's reads of the step: the envelope peaks of ``xs[plan_from:]``
        and of x_0 (:meth:`ObservationGlue.plan_peaks`, :meth:`~ObservationGlue.state_peaks`: :meth:`step_peaks`)
        and, with ``action``, its action for u_0 = ws[0, :K] at x_0 (:meth:`step_action`). ``x0``: the caller's x_0
        buffer (n_x,) read in place when :meth:`step` gets that very array (:attr:`ObservationGlue.x0`; another x_0
        is copied into it)."""
        if self._step is None:
            raise RuntimeError("StepGlue.bind_outputs needs bind_step first")
        n = self._keep[0].N
        if not 0 <= plan_from <= n:
            raise ValueError(f"StepGlue.bind_outputs: plan_from must be in [0, {n}] (got {plan_from})")
        table, sizes = self._step.keep
        sizes[6] = plan_from
        if x0 is not None:
            if x0.shape != self.x0.shape:
                raise ValueError(f"StepGlue.bind_outputs: x0 must have shape {self.x0.shape} (got {x0.shape})")
            table[6] = ctypes.cast(_ptr(x0), ctypes.c_void_p).value
            self.x0 = x0
        if action is not None:
            if action.num_rotors > self._keep[0].nu:
                raise ValueError("StepGlue.bind_outputs: the action has more rotors than u has entries")
            sizes[7], sizes[8] = action.num_rotors, int(action.acceleration)
            table[len(table) - 3] = ctypes.cast(_ptr(action.constants), ctypes.c_void_p).value
            table[len(table) - 2] = action.out.ctypes.data
            self._action = action

    @property
    def norm(self) -> float:
        """max |z| of the last :meth:`apply` or :meth:`step` whose solution was finite."""
        return float(self._norm[0])

    @property
    def has_step(self) -> bool:
        """Whether :meth:`bind_step` bound :meth:`step`."""
        return self._step is not None

    def step_peaks(self) -> tuple[tuple[float, float, float] | None, tuple[float, float, float] | None]:
        """The peaks of the plan and of x_0 (``None``: not finite) that the last :meth:`step` computed."""
        o = self.step_values
        return (tuple(o[9:12]) if o[12] else None), (tuple(o[13:16]) if o[16] else None)

    def step_action(self) -> np.ndarray | None:
        """The action (K,) float32 the last :meth:`step` computed, as :class:`ActionGlue` maps it; ``None`` where
        u_0 is not finite."""
        return self._action.out.copy() if self.step_values[17] else None

    def mu_text(self) -> str:
        """The last :meth:`step`'s final QP mu as ``f"{mu:.2e}"`` writes it (formatted in C: :func:`format_e2`)."""
        return self._mu_text.value.decode()

    def step(self, x0: np.ndarray) -> int:
        """glue_step on x_0 (n_x,): the linearisation's flag; :attr:`step_out` (as floats: :attr:`step_values`) holds
        the status (-1: that flag was not 0, -2: the linearisation or x_0 is not finite and nothing was solved, else
        the QP's code), whether the solution is finite, whether it was accepted (and applied), the times of the
        phases' boundaries and the outputs of :meth:`bind_outputs`."""
        if x0 is not self.x0:
            np.copyto(self.x0, x0)
        flag = self._step()
        self.step_values = self.step_out.tolist()
        return flag

    def apply(self, step: bool = True) -> float | None:
        """The full step of the QP solution in ``parts`` (x, u, s) on the guess (``step=False``: only the check);
        max |z|, or ``None`` (guess untouched) if an entry is not finite."""
        if not (self._apply() if step else self._check()):
            return None
        return self.norm

    def shift(self) -> int:
        """:meth:`RTISolver.shift` of the guess (u_{N-1} repeated, x_N propagated); the model step's flag."""
        return self._shift()  # (an int: restype c_int)


class ActionGlue:
    """u_0 = gamma_dot to the env's normalised action, the numpy operations of ``NMPCPolicy._action`` in C.

    Rate mode: the rotor-rate command sqrt(clip(gamma + u_0 dt, omega_min^2, omega_max^2)) through
    :func:`~uav_perception_env.spaces.rate_action`; acceleration mode: Omega_dot = u_0 / (2 Omega) through
    :func:`~uav_perception_env.spaces.acceleration_action`; both clipped to [-1, 1], float32.
    """

    def __init__(self, platform: Platform, action_mode: str, control_period: float) -> None:
        if action_mode not in ACTION_MODES:
            raise ValueError(f"ActionGlue: action_mode must be one of {ACTION_MODES} (got {action_mode!r})")
        k = platform.num_rotors
        self.u, self.gamma = np.zeros(k), np.zeros(k)
        self._out = np.zeros(k, dtype=np.float32)
        # the Python floats of _action: omega_min**2 and omega_max - omega_min are rounded as there
        self._c = np.array([control_period, platform.omega_min**2, platform.omega_max**2, platform.omega_min,
                            platform.omega_max - platform.omega_min, platform.omega_dot_max, platform.omega_dot_min],
                           dtype=np.float64)
        self.num_rotors, self.acceleration = k, action_mode == "acceleration"
        self.constants, self.out = self._c, self._out
        self._call = functools.partial(glue_library().glue_action, k, int(self.acceleration),
                                       _ptr(self.u), _ptr(self.gamma), _ptr(self._c),
                                       self._out.ctypes.data_as(ctypes.POINTER(ctypes.c_float)))

    def __call__(self, u0: np.ndarray, x0: np.ndarray) -> np.ndarray | None:
        """The action (K,) float32 for u_0 (K,) at the state x_0; ``None`` where u_0 is not finite."""
        np.copyto(self.u, u0)
        np.copyto(self.gamma, x0[GAMMA_START:])
        if not self._call():
            return None
        return self._out.copy()
