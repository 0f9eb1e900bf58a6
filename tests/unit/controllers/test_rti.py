"""RTI/SQP solver: agreement with IPOPT, status by name, and the policy's fallback ladder."""

import gymnasium as gym
import numpy as np
import pytest

import uav_perception_env  # noqa: F401  (registers the ids)
from controllers import FallbackRung, NMPCConfig, NMPCPolicy, OCPOptions, QPStatus
from controllers.ipopt import IpoptOCPSolver
from controllers.ocp import PerceptionOCP
from controllers.qp import OSQPSettings, PIQPSettings, QPResult
from controllers.riccati import RiccatiSettings
from controllers.rti import RTIOptions, RTISolver
from uav_perception_env.camera import Camera
from uav_perception_env.presets import get_platform
from uav_perception_env.state import hover_state


def _small_problem():
    platform = get_platform("quad_x")
    ocp = PerceptionOCP(platform, Camera(), OCPOptions(horizon=10, num_obstacles=1))
    lay = ocp.params
    ps = np.zeros((11, ocp.np))
    ps[:, lay.target_position] = [2.0, 0.5, 0.0]
    ps[:, lay.obstacles] = [0.3, 0.6, 0.0]  # violated at the start: the slack is active
    ps[:, lay.target_distance] = 1.5
    ps[:, lay.d_min] = 1.0
    return platform, ocp, ps


SQP_OPTIONS = {
    "riccati": RTIOptions(qp_backend="riccati", riccati=RiccatiSettings(tol=1e-10, step_tol=1e-9, max_iter=60)),
    "piqp": RTIOptions(qp_backend="piqp", piqp=PIQPSettings(eps_abs=1e-10, eps_rel=1e-10, max_iter=100)),
}


@pytest.mark.parametrize("backend", sorted(SQP_OPTIONS))
def test_converged_sqp_agrees_with_ipopt(backend):
    platform, ocp, ps = _small_problem()
    x0 = hover_state(platform, np.zeros(3))
    sqp = RTISolver(ocp, SQP_OPTIONS[backend])
    sqp.set_parameters(ps)
    sqp.initialize(x0)
    info = sqp.solve(x0, max_iterations=60, tolerance=1e-9)
    assert info.status is QPStatus.SOLVED and info.step_norm < 1e-7
    ipopt = IpoptOCPSolver(ocp)
    res = ipopt.solve(x0, ps, np.tile(x0, (11, 1)), np.zeros((10, ocp.nw)))
    assert res.success, res.status
    assert sqp.objective() == pytest.approx(res.objective, rel=1e-6)
    u_sqp, u_ip = sqp.ws[0, : ocp.nu], res.ws[0, : ocp.nu]
    np.testing.assert_allclose(u_sqp, u_ip, rtol=1e-5, atol=1e-3)
    assert sqp.dynamics_defect() < 1e-8


def test_hpipm_backend_reaches_the_same_sqp_solution():
    platform, ocp, ps = _small_problem()
    x0 = hover_state(platform, np.zeros(3))
    ref = RTISolver(ocp, SQP_OPTIONS["piqp"])
    other = RTISolver(ocp, RTIOptions(qp_backend="hpipm"))
    for solver in (ref, other):
        solver.set_parameters(ps)
        solver.initialize(x0)
    ref.solve(x0, max_iterations=40, tolerance=1e-8)
    info = other.step(x0)
    assert info.status is QPStatus.SOLVED
    assert {"preparation", "feedback", "linearization", "qp_update", "qp"} <= set(info.times)
    other.solve(x0, max_iterations=40, tolerance=1e-6)
    assert other.objective() == pytest.approx(ref.objective(), rel=1e-3)


def test_osqp_backend_same_interface_and_status_by_name():
    platform, ocp, ps = _small_problem()
    x0 = hover_state(platform, np.zeros(3))
    solver = RTISolver(ocp, RTIOptions(qp_backend="osqp", osqp=OSQPSettings(max_iter=20)))
    solver.set_parameters(ps)
    solver.initialize(x0)
    before = solver.objective()
    info = solver.step(x0)
    # 20 ADMM iterations do not solve this QP: reported by name and not applied
    assert info.status is QPStatus.MAX_ITERATIONS and not info.accepted
    assert solver.objective() == before
    assert {"preparation", "feedback", "linearization", "qp_update", "qp"} <= set(info.times)


class ScriptedBackend:
    """A QP backend that fails on command: a status to return, or an exception to raise."""

    name = "scripted"

    def __init__(self):
        from controllers.qp import PIQPBackend

        self.inner = PIQPBackend()
        self.fail_with: QPStatus | None = None
        self.raise_error = False

    def setup(self, *args, **kwargs):
        self.inner.setup(*args, **kwargs)

    def update(self, **kwargs):
        self.inner.update(**kwargs)

    def solve(self, z0=None, y0=None):
        if self.raise_error:
            raise RuntimeError("backend crashed")
        res = self.inner.solve(z0, y0)
        if self.fail_with is not None:
            return QPResult(self.fail_with, res.z * np.nan, res.y, res.iterations)
        return res


@pytest.fixture(scope="module")
def scripted_policy():
    env = gym.make("UAVPerception/FollowObstacles-v0")
    backend = ScriptedBackend()
    cfg = NMPCConfig(rti=RTIOptions(qp_backend=backend), initial_iterations=3, reinitialise_after=60)
    policy = NMPCPolicy.from_env(env, config=cfg, horizon=10)
    yield env, policy, backend
    env.close()


def test_fallback_ladder_each_rung(scripted_policy):
    env, policy, backend = scripted_policy
    obs, info = env.reset(seed=0)
    policy.reset(info)
    backend.fail_with, backend.raise_error = None, False
    for _ in range(3):
        action, state = policy.predict(obs)
        assert state is None and policy.last_info["fallback_rung"] is FallbackRung.NONE
        obs, *_ = env.step(action)
    # an infeasible QP: the shifted previous plan, for the plan's remaining N - 1 steps
    backend.fail_with = QPStatus.PRIMAL_INFEASIBLE
    rungs = []
    for _ in range(10):
        action, _ = policy.predict(obs)
        assert np.all(np.isfinite(action)) and np.all(np.abs(action) <= 1)
        assert policy.last_info["status"] == "primal_infeasible"
        rungs.append(policy.last_info["fallback_rung"])
        obs, *_ = env.step(action)
    assert rungs[:9] == [FallbackRung.SHIFTED] * 9
    # the plan is used up: hover
    assert rungs[9] is FallbackRung.HOVER
    # a crashing backend: reported as an error, never raised
    backend.fail_with, backend.raise_error = None, True
    action, _ = policy.predict(obs)
    assert policy.last_info["qp_status"] is QPStatus.ERROR and "crashed" in policy.last_info["message"]
    assert policy.last_info["fallback_rung"] is FallbackRung.HOVER
    # a non-finite guess (e.g. diverged linearisation point): re-initialise from the measured state
    backend.raise_error = False
    policy.solver.xs[5, 0] = np.nan
    action, _ = policy.predict(obs)
    assert policy.last_info["qp_status"] is QPStatus.NON_FINITE
    assert policy.last_info["fallback_rung"] is FallbackRung.REINITIALISE
    assert np.all(np.isfinite(policy.solver.xs))
    # and the controller recovers
    obs, *_ = env.step(action)
    policy.predict(obs)
    assert policy.last_info["fallback_rung"] is FallbackRung.NONE


def test_max_iteration_result_with_large_residual_is_rejected(scripted_policy):
    env, policy, backend = scripted_policy
    obs, info = env.reset(seed=1)
    policy.reset(info)
    backend.fail_with, backend.raise_error = None, False
    policy.predict(obs)
    backend.fail_with = QPStatus.MAX_ITERATIONS  # with a NaN primal: not applied
    policy.predict(obs)
    assert policy.last_info["accepted"] is False
    assert policy.last_info["fallback_rung"] is FallbackRung.SHIFTED
    backend.fail_with = None


@pytest.mark.parametrize("mode", ["rate", "acceleration"])
def test_action_maps_to_planned_input_exactly(mode):
    env = gym.make("UAVPerception/FollowObstacles-v0", action_mode=mode)
    policy = NMPCPolicy.from_env(env, horizon=10, config=NMPCConfig(initial_iterations=2))
    obs, info = env.reset(seed=0)
    policy.reset(info)
    action, _ = policy.predict(obs)
    u0 = policy.last_info["control"]
    pf = env.unwrapped.platform
    gamma = (env.unwrapped.observation_layout.unpack(obs)["rotor_rates"].astype(float)) ** 2
    T = env.unwrapped.sim_config.control_period
    a = action.astype(float)
    if mode == "rate":
        cmd = pf.omega_min + 0.5 * (a + 1) * (pf.omega_max - pf.omega_min)
        u_plant = (cmd**2 - gamma) / T
    else:
        u_plant = 2 * np.sqrt(gamma) * np.where(a >= 0, a * pf.omega_dot_max, -a * pf.omega_dot_min)
    inside = np.abs(a) < 1
    np.testing.assert_allclose(u_plant[inside], u0[inside], rtol=1e-4, atol=2.0)
    env.close()


def test_config_validation():
    with pytest.raises(ValueError, match="prediction"):
        NMPCConfig(prediction="oracle")
    with pytest.raises(ValueError, match=r"disturbance_time_constant must be finite and > 0 s \(got 0.0\)"):
        NMPCConfig(disturbance_observer=True, disturbance_time_constant=0.0)
    with pytest.raises(ValueError, match="qp_backend"):
        RTISolver(_small_problem()[1], RTIOptions(qp_backend="cplex"))


def test_riccati_and_piqp_solve_the_same_qp():
    platform, ocp, ps = _small_problem()
    x0 = hover_state(platform, np.zeros(3))
    x0[7:10] = [0.5, -0.3, 0.1]  # moving: the first QP has active obstacle, FoV and rate rows
    sols = {}
    for name in ("riccati", "piqp"):
        solver = RTISolver(ocp, SQP_OPTIONS[name])
        solver.set_parameters(ps)
        solver.initialize(hover_state(platform, np.zeros(3)))
        info = solver.step(x0)
        assert info.status is QPStatus.SOLVED, name
        sols[name] = (solver.xs.copy(), solver.ws.copy())
    np.testing.assert_allclose(sols["riccati"][1][:, : ocp.nu], sols["piqp"][1][:, : ocp.nu], rtol=1e-5, atol=1e-2)
    np.testing.assert_allclose(sols["riccati"][1][:, ocp.nu:], sols["piqp"][1][:, ocp.nu:], atol=1e-4)
    np.testing.assert_allclose(sols["riccati"][0], sols["piqp"][0], rtol=1e-6, atol=1e-6)


def test_auto_backend_without_compiler_uses_piqp_and_the_virtual_machine(monkeypatch):
    import controllers.linearization as lin
    import controllers.rti as rti

    monkeypatch.setattr(rti, "compiler_available", lambda: False)
    monkeypatch.setattr(lin, "compile_native", lambda fun: None)
    platform, ocp, ps = _small_problem()
    solver = RTISolver(ocp)
    assert solver.backend_name == "piqp" and not solver.linearizer.compiled
    solver.set_parameters(ps)
    x0 = hover_state(platform, np.zeros(3))
    solver.initialize(x0)
    assert solver.step(x0).status is QPStatus.SOLVED
