"""The one control pipeline under every front end: the same trajectory everywhere, the action
convention, tasks, per-swarm filter/residual masks, and the layering of the package."""

import math
import pickle
import subprocess
import sys
from pathlib import Path

import gymnasium
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose
from pettingzoo.test import api_test

import swarm_env
from swarm_env import Circle, PeriodicTask, SwarmConfig, SwarmPipeline
from swarm_env.base_model import base_forces
from swarm_env.evaluation import Controller, simulate
from swarm_env.gym_env import SwarmCBFEnv, SwarmCBFVectorEnv
from swarm_env.rl import RobotSlotVecEnv
from swarm_env.tasks import StepContext, Task
from swarm_env.wrappers import CBFSafetyFilter, FrequencyResponseEvaluator

STEPS = 120
SEED = 11


# ----------------------------------------------------------------------------- one trajectory everywhere
def _pettingzoo(gamma, evaluator_period=None, **overrides):
    env = swarm_env.parallel_env(max_episode_steps=STEPS, **overrides)
    env = env if gamma is None else CBFSafetyFilter(env, gamma=gamma)
    if evaluator_period is not None:
        env = FrequencyResponseEvaluator(env, period=evaluator_period)  # injects the field (19) with this T_f
    obs, infos = env.reset(seed=SEED)
    states = [env.unwrapped.state().copy()]
    policy = swarm_env.BaseModelPolicy()
    while env.agents:
        obs, _, _, _, infos = env.step(policy(obs, infos))
        states.append(env.unwrapped.state().copy())
    return np.array(states)


def _aec(gamma):
    env = swarm_env.env(max_episode_steps=STEPS)
    if gamma is not None:
        CBFSafetyFilter(env.unwrapped, gamma=gamma)  # installs the filter in the env's pipeline
    env.reset(seed=SEED)
    base = env.unwrapped
    states = [base.state().copy()]
    for agent in env.agent_iter():
        _, _, term, trunc, info = env.last()
        env.step(None if term or trunc else info["reference_action"])
        if agent == base.possible_agents[-1] and base.core.steps[0] == len(states):
            states.append(base.state().copy())
    return np.array(states)


def _gym(gamma):
    env = gymnasium.make("SwarmCBF-v0", gamma=gamma, max_episode_steps=STEPS)
    _, info = env.reset(seed=SEED)
    states = [env.unwrapped.state().copy()]
    done = False
    while not done:
        _, _, term, trunc, info = env.step(info["reference_action"])
        done = term or trunc
        states.append(env.unwrapped.state().copy())
    return np.array(states)


def _gym_vector(gamma):
    envs = SwarmCBFVectorEnv(num_envs=3, gamma=gamma, max_episode_steps=STEPS + 5)
    _, infos = envs.reset(seed=SEED)
    states = [envs.state()[0].copy()]
    for _ in range(STEPS):
        _, _, _, _, infos = envs.step(infos["reference_action"])
        states.append(envs.state()[0].copy())
    return np.array(states)


def _sb3(gamma):
    env = RobotSlotVecEnv(num_swarms=2, gamma=gamma, max_episode_steps=STEPS + 5)
    env.seed(SEED)
    env.reset()
    infos = env.reset_infos  # SB3 keeps the reset's infos here
    states = [env.state()[0].copy()]
    for _ in range(STEPS):
        _, _, _, infos = env.step(np.stack([i["reference_action"] for i in infos]))
        states.append(env.state()[0].copy())
    return np.array(states)


@pytest.mark.filterwarnings("ignore:episodes of")
@pytest.mark.parametrize("gamma", [None, 5.0])
def test_every_front_end_gives_the_same_trajectory_from_one_seed(gamma):
    """Stepping each front end with its own reference action reproduces the paper's controller, bit for bit."""
    ref = _pettingzoo(gamma)
    assert ref.shape == (STEPS + 1, 20, 4)
    assert np.abs(ref[-1, :, 2:]).max() > 0  # the swarm moved
    for name, run in [("aec", _aec), ("gym", _gym), ("gym_vector", _gym_vector), ("sb3", _sb3)]:
        states = run(gamma)
        assert states.shape == ref.shape, name
        assert np.array_equal(states, ref), f"{name} differs from the PettingZoo env by {np.abs(states - ref).max()}"
    assert np.array_equal(_pettingzoo(gamma, evaluator_period=2.0), _pettingzoo(gamma, field_period=2.0))
    # the sweep's engine, started from the same state, runs the same controller
    cfg = SwarmConfig.paper_case(1)
    ctrl = Controller("c", "base", gamma)
    trace = simulate(cfg, [ctrl], np.array([cfg.field_period]), ref[0][None, :, :2], STEPS, condition="sampled")
    pos = ref[..., :2]
    extent = pos.max(axis=1) - pos.min(axis=1)
    assert np.array_equal(trace.rho[0], extent[:, 1] / extent[:, 0])
    d = np.linalg.norm(pos[:, :, None] - pos[:, None], axis=-1) + np.where(np.eye(20, dtype=bool), np.inf, 0)
    assert_allclose(trace.min_distance[0], d.min(axis=(1, 2)), rtol=1e-12)


def test_same_seed_same_initial_swarm_in_every_front_end_and_batch_size():
    cfg = SwarmConfig.paper_case(1, layout="random")  # the layout draws from the generator too
    one = SwarmPipeline(cfg, batch_size=1)
    many = SwarmPipeline(cfg, batch_size=5)
    one.reset(seed=3)
    many.reset(seed=3)
    assert np.array_equal(one.state()[0], many.state()[0])
    env = swarm_env.parallel_env(cfg)
    env.reset(seed=3)
    gym_env = SwarmCBFEnv(cfg, gamma=None)
    gym_env.reset(seed=3)
    assert np.array_equal(env.state(), one.state()[0])
    assert np.array_equal(gym_env.state(), one.state()[0])


# ----------------------------------------------------------------------------- the action convention
def test_reference_action_round_trips_exactly_and_residual_zero_is_the_base_model():
    plain = SwarmPipeline(batch_size=2, gamma=5.0)
    resid = SwarmPipeline(batch_size=2, gamma=5.0, residual=True)
    _, info_p = plain.reset(seed=0)
    _, info_r = resid.reset(seed=0)
    assert np.array_equal(info_r.robot["reference_action"], np.zeros((2, 20, 2)))  # in residual units
    for _ in range(50):
        assert np.array_equal(plain.nominal_forces(info_p.robot["reference_action"]), base_forces(plain.core).raw)
        _, _, _, _, info_p = plain.step(info_p.robot["reference_action"])
        _, _, _, _, info_r = resid.step(info_r.robot["reference_action"])
    assert np.array_equal(plain.state(), resid.state())
    # a residual correction adds action_scale * a newtons to the base model
    u = resid.nominal_forces(np.full((2, 20, 2), 0.25))
    assert_allclose(u, base_forces(resid.core).raw + 0.25 * 32.0, rtol=0, atol=1e-12)


def test_per_swarm_filter_and_residual_masks():
    pipe = SwarmPipeline(batch_size=3, gamma=[np.nan, 5.0, 20.0], residual=np.array([True, False, True]))
    pipe.reset(seed=1)
    assert np.array_equal(pipe.filtered, [False, True, True])
    f = base_forces(pipe.core)
    ref = pipe.reference_forces()
    assert np.array_equal(ref[0], f.total[0])
    assert np.array_equal(ref[1], f.raw[1])  # eq. 2 unfiltered, eq. 14 behind it
    actions = np.full((3, 20, 2), 5.0)
    _, _, _, _, infos = pipe.step(actions)
    cbf = infos.robot["cbf"]
    assert np.array_equal(cbf["u_safe"][0], cbf["u_nominal"][0])  # swarm 0 is not filtered
    assert np.array_equal(infos.swarm["cbf"]["filtered"], [False, True, True])
    assert infos.swarm["cbf"]["mean_intervention"][1] > 0
    agent = infos.agent(1, 4)
    assert agent["cbf"]["status"] in ("unconstrained", "optimal", "relaxed")
    assert agent["min_distance"] > 0


@pytest.mark.parametrize(
    ("kwargs", "error", "match"),
    [
        ({"action_scale": 0.0}, ValueError, "action_scale"),
        ({"action_scale": "big"}, TypeError, "action_scale"),
        ({"residual": 1}, TypeError, "residual"),
        ({"residual": np.array([True, False])}, TypeError, "residual"),
        ({"gamma": [5.0, 5.0]}, ValueError, "gamma"),
        ({"gamma": -1.0}, ValueError, "gamma"),
        ({"gamma": "5"}, TypeError, "gamma"),
        ({"max_episode_steps": 0}, ValueError, "max_episode_steps"),
        ({"intervention_penalty": -0.1}, ValueError, "intervention_penalty"),
        ({"task": "gapp"}, ValueError, "task must be one of"),
        ({"task": 3}, TypeError, "task"),
    ],
)
def test_bad_pipeline_arguments(kwargs, error, match):
    with pytest.raises(error, match=match):
        SwarmPipeline(batch_size=3, **kwargs)


def test_actions_are_validated():
    pipe = SwarmPipeline(batch_size=2)
    pipe.reset(seed=0)
    with pytest.raises(ValueError, match="shape"):
        pipe.step(np.zeros((2, 19, 2)))
    with pytest.raises(ValueError, match="finite"):
        pipe.step(np.full((2, 20, 2), np.nan))


def test_truncation_and_partial_reset():
    pipe = SwarmPipeline(batch_size=3, max_episode_steps=4)
    pipe.reset(seed=0)
    for k in range(4):
        *_, truncated, _ = pipe.step(np.zeros((3, 20, 2)))
        assert truncated.all() == (k == 3)
    before = pipe.state().copy()
    obs, infos = pipe.reset(indices=[1])
    assert np.array_equal(pipe.core.steps, [4, 0, 4])
    assert np.array_equal(pipe.state()[[0, 2]], before[[0, 2]])
    assert obs.shape == (3, 20, 47)
    assert infos.swarm["time"][1] == 0.0


# ----------------------------------------------------------------------------- tasks
class GatherTask(Task):
    """A user-written task: gather at the origin, done when everyone is within 2 m of it."""

    name = "gather"

    def configure(self, config):
        return config.replace(field="none")

    def reward(self, ctx: StepContext):
        return -np.linalg.norm(ctx.core.positions, axis=-1)

    def terminated(self, ctx):
        return np.linalg.norm(ctx.core.positions, axis=-1).max(axis=1) < 2.0

    def info(self, ctx):
        return {"spread": np.linalg.norm(ctx.core.positions, axis=-1).max(axis=1)}


def test_a_user_task_runs_in_every_front_end():
    task = GatherTask()
    env = swarm_env.parallel_env(task=task, n_robots=6)
    obs, infos = env.reset(seed=0)
    obs, rewards, terms, truncs, infos = env.step({a: np.zeros(2) for a in env.agents})
    assert rewards["robot_0"] == pytest.approx(-np.linalg.norm(env.state()[0, :2]))
    assert "spread" in infos["robot_0"]
    assert env.config.field == "none"
    gym_env = SwarmCBFEnv(task=task, n_robots=6, gamma=5.0)
    gym_env.reset(seed=0)
    steps, term = 0, False
    while not term and steps < 400:  # pull everyone in: the task ends the episode
        p = gym_env.state()[:, :2]
        _, _, term, _, info = gym_env.step(np.clip(-p, -1, 1).reshape(-1))
        steps += 1
    assert term
    assert info["spread"] < 2.0
    vec = RobotSlotVecEnv(num_swarms=2, task=task, n_robots=6, gamma=None)
    vec.reset()
    _, r, _, _ = vec.step(np.zeros((12, 2)))
    assert r.shape == (12,)


def test_task_by_name_and_default_from_the_field():
    assert isinstance(SwarmPipeline().task, PeriodicTask)
    assert type(SwarmPipeline(SwarmConfig(field="source")).task).__name__ == "SourceTask"
    assert type(SwarmPipeline(SwarmConfig(field="none")).task).__name__ == "FieldTask"
    src = SwarmPipeline(task=swarm_env.SourceTask(source=(3.0, 4.0)))
    assert src.config.field == "source"
    assert src.config.source == (3.0, 4.0)
    with pytest.raises(ValueError, match="periodic"):
        SwarmPipeline(SwarmConfig(field="none"), task="periodic")
    assert PeriodicTask(period=2.0).spec()["period"] == 2.0


def test_periodic_task_takes_one_period_per_swarm():
    pipe = SwarmPipeline(task=PeriodicTask(period=[1.0, 4.0]), batch_size=2)
    pipe.reset(seed=0)
    assert_allclose(pipe.core.field.period, [1.0, 4.0])


# ----------------------------------------------------------------------------- obstacles: signed distance
def test_start_state_inside_an_obstacle_is_refused():
    with pytest.raises(ValueError, match="inside obstacle 0"):
        swarm_env.parallel_env(obstacles=(Circle((0.0, 0.5), 0.3),)).reset(seed=0)


def test_a_robot_inside_a_disc_is_pushed_out_and_its_cbf_row_reports_h_below_zero():
    disc = Circle((0.0, 0.0), 1.0)
    cfg = SwarmConfig(n_robots=2, obstacles=(disc,), field="none", initial_positions=((3.0, 0.0), (5.0, 0.0)), init_noise=0.0)
    pipe = SwarmPipeline(cfg, gamma=5.0)
    pipe.reset(seed=0)
    pipe.core.set_state([[[0.6, 0.0], [5.0, 0.0]]], 0.0)  # robot 0 now 0.4 m deep inside
    f = base_forces(pipe.core)
    assert f.f_O[0, 0, 0] == pytest.approx(cfg.k_O)
    assert f.f_O[0, 0, 1] == 0.0  # outwards, full strength
    _, _, _, _, infos = pipe.step(np.zeros((1, 2, 2)))
    assert infos.robot["cbf"]["min_h"][0, 0] < 0
    assert infos.robot["cbf"]["u_safe"][0, 0, 0] > 0  # the filter pushes it out too
    for _ in range(200):
        pipe.step(np.zeros((1, 2, 2)))
    d, _ = disc.signed_distance(pipe.core.positions[0, :1])
    assert d[0] > 0


# ----------------------------------------------------------------------------- AEC, pickling
def test_aec_env_passes_the_api_test():
    api_test(swarm_env.env(n_robots=4, max_episode_steps=30), num_cycles=60)


def test_envs_pickle_for_subprocess_vector_envs():
    env = CBFSafetyFilter(swarm_env.parallel_env(n_robots=4), gamma=3.0)
    clone = pickle.loads(pickle.dumps(env))
    assert clone.unwrapped.pipeline.safety_filter.gamma == 3.0
    for e in (env, clone):
        e.reset(seed=2)
    assert np.array_equal(env.unwrapped.state(), clone.unwrapped.state())
    gym_env = pickle.loads(pickle.dumps(SwarmCBFEnv(n_robots=4, gamma=None, action_scale=8.0)))
    assert gym_env.pipeline.action_scale == 8.0


# ----------------------------------------------------------------------------- layers
ROOT = Path(__file__).resolve().parent.parent


def _loaded_after(statement):
    code = (
        f"import sys; {statement}; "
        "print(','.join(m for m in ('numba', 'pandas', 'cvxpy', 'matplotlib', 'torch', 'swarm_env.evaluation.sweep') "
        "if m in sys.modules))"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True)
    return r.stdout.strip()


def test_import_swarm_env_loads_no_heavy_dependency():
    assert _loaded_after("import swarm_env") == ""


def test_wrappers_load_no_sweep_or_pandas():
    assert _loaded_after("import swarm_env.wrappers") == ""


def test_one_wrappers_module():
    import swarm_env.wrappers.cbf_filter as mod

    assert mod.CBFSafetyFilter is CBFSafetyFilter
    assert Path(mod.__file__).resolve().is_relative_to((ROOT / "swarm_env").resolve())
    r = subprocess.run([sys.executable, "-c", "import wrappers"], capture_output=True, text=True, cwd="/", timeout=60)
    assert r.returncode != 0  # no second, top-level copy is installed


def test_default_action_scale_covers_the_base_model_and_is_a_power_of_two():
    assert math.log2(swarm_env.DEFAULT_ACTION_SCALE).is_integer()
    assert swarm_env.DEFAULT_ACTION_SCALE >= 18.2  # the largest base-model component in the paper's cases (README)


@pytest.mark.parametrize("gamma", [None, 5.0])
def test_geometry_and_field_gradient_are_computed_once_per_step(monkeypatch, gamma):
    import swarm_env.core as core_mod

    counts = {"geometry": 0, "gradient": 0}
    real_geometry, real_gradient = core_mod.pair_geometry, core_mod.unit_gradient

    def geometry(*args, **kwargs):
        counts["geometry"] += 1
        return real_geometry(*args, **kwargs)

    def gradient(*args, **kwargs):
        counts["gradient"] += 1
        return real_gradient(*args, **kwargs)

    monkeypatch.setattr(core_mod, "pair_geometry", geometry)
    monkeypatch.setattr(core_mod, "unit_gradient", gradient)
    env = swarm_env.parallel_env()
    env = env if gamma is None else CBFSafetyFilter(env, gamma=gamma, use_numba=False)  # numpy rows reuse the geometry
    obs, infos = env.reset(seed=0)
    counts.update(geometry=0, gradient=0)
    for _ in range(5):
        obs, _, _, _, infos = env.step(swarm_env.BaseModelPolicy()(obs, infos))
    assert counts == {"geometry": 5, "gradient": 5}


# ----------------------------------------------------------------------------- review findings (regressions)
def test_a_source_field_object_keeps_its_source_points():
    from swarm_env import SourceField

    pipe = SwarmPipeline(SwarmConfig(field=SourceField((-30.0, 5.0))))
    assert_allclose(pipe.core.field.source, [-30.0, 5.0])
    batched = SwarmPipeline(SwarmConfig(field=SourceField([[1.0, 2.0], [3.0, 4.0]])), batch_size=2)
    assert_allclose(batched.core.field.source, [[1.0, 2.0], [3.0, 4.0]])
    named = SwarmPipeline(SwarmConfig(field=SourceField((-30.0, 5.0))), task=swarm_env.SourceTask(source=(1.0, 1.0)))
    assert named.config.source == (1.0, 1.0)


@pytest.mark.parametrize("gamma", [float("nan"), np.True_, np.inf])
def test_scalar_gamma_must_be_a_positive_number(gamma):
    with pytest.raises((ValueError, TypeError), match="gamma"):
        SwarmPipeline(gamma=gamma)
    with pytest.raises((ValueError, TypeError), match="gamma"):
        CBFSafetyFilter(swarm_env.parallel_env(), gamma=gamma)


def test_intervention_penalty_needs_a_filter_and_is_accepted_everywhere():
    with pytest.raises(ValueError, match="intervention_penalty needs the safety filter"):
        RobotSlotVecEnv(num_swarms=1, gamma=None, intervention_penalty=3.0)
    env = gymnasium.make("SwarmCBF-v0", gamma=5.0, intervention_penalty=1.0)
    assert env.unwrapped.pipeline.intervention_penalty == 1.0


def test_bad_reset_arguments_name_the_argument():
    pipe = SwarmPipeline(batch_size=2)
    with pytest.raises(RuntimeError, match="before reset"):
        pipe.step(np.zeros((2, 20, 2)))
    with pytest.raises(ValueError, match="positions must broadcast"):
        pipe.reset(positions=np.zeros((3, 20, 2)))
    with pytest.raises(ValueError, match="velocities must broadcast"):
        pipe.reset(velocities=np.zeros((5, 2)))
    with pytest.raises(ValueError, match="velocities must be within"):
        pipe.reset(velocities=100.0)
    obs, _ = pipe.reset(seed=0)
    before = pipe.state().copy()
    pipe.reset(indices=[])  # nothing to reset
    assert np.array_equal(pipe.state(), before)
    with pytest.raises(ValueError, match="period"):
        PeriodicTask(period=[1.0, -2.0])
    with pytest.raises(TypeError, match="period"):
        PeriodicTask(period="a")
    with pytest.raises((TypeError, ValueError), match="source"):
        swarm_env.SourceTask(source=5)


class _BadTask(Task):
    def __init__(self, what):
        self.what = what

    def reward(self, ctx):
        return np.full(ctx.core.positions.shape[:2], np.nan if self.what == "nan" else 0.0)

    def info(self, ctx):
        return {"min_distance": np.zeros(ctx.core.batch_size)} if self.what == "clash" else {}

    def observe(self, core):
        return np.zeros(core.positions.shape[:2] + (5,), np.float32) if self.what == "width" else super().observe(core)


@pytest.mark.parametrize(("what", "match"), [("nan", "non-finite"), ("clash", "clashes"), ("width", "observe returned shape")])
def test_a_task_that_breaks_the_contract_gets_a_clear_error(what, match):
    pipe = SwarmPipeline(task=_BadTask(what))
    with pytest.raises(ValueError, match=match):
        pipe.reset(seed=0)
        pipe.step(np.zeros((1, 20, 2)))


class _NeverDone(GatherTask):
    def terminated(self, ctx):
        return np.zeros(ctx.core.batch_size, dtype=bool)


def test_vector_env_masks_the_task_info_of_a_discarded_autoreset_step():
    envs = SwarmCBFVectorEnv(num_envs=2, gamma=None, max_episode_steps=3, task=_NeverDone(), n_robots=4)
    envs.reset(seed=0)
    for _ in range(3):
        _, _, _, trunc, infos = envs.step(np.zeros((2, 8)))
    assert trunc.all() and infos["_spread"].all()
    _, _, _, _, infos = envs.step(np.zeros((2, 8)))  # the autoreset step
    assert not infos["_spread"].any() and not infos["_applied_force"].any()
    assert infos["_min_distance"].all()  # state infos describe the new episodes


def test_sweep_runs_a_residual_policy_as_a_correction_to_the_base_model():
    cfg = SwarmConfig.paper_case(1)
    zero = Controller("zero-residual", lambda obs: np.zeros(obs.shape[:2] + (2,)), 5.0, "paper", True)
    base = Controller("base", "base", 5.0, "paper")
    pos0 = np.stack([_pettingzoo(None)[0][:, :2]] * 2)
    trace = simulate(cfg, [zero, base], np.array([2.0, 2.0]), pos0, 100)
    assert np.array_equal(trace.rho[0], trace.rho[1])
    bad = Controller("bad", lambda obs: np.zeros(2), None)
    with pytest.raises(ValueError, match="returned actions of shape"):
        simulate(cfg, [bad], np.array([2.0]), pos0[:1], 3)


@pytest.mark.filterwarnings("ignore:episodes of")
def test_evaluator_uses_the_configured_periodic_field_and_needs_a_time_limit():
    from swarm_env import PeriodicField

    field = PeriodicField(0.01, 32.0, period=8.0, axis=1, phase=1.0)
    env = FrequencyResponseEvaluator(swarm_env.parallel_env(field=field, max_episode_steps=200), period=2.0)
    assert env.field.axis == 1
    assert env.field.phase == 1.0
    assert env.field.period == 2.0
    with pytest.raises(ValueError, match="never ends"):
        FrequencyResponseEvaluator(SwarmCBFEnv(gamma=None), period=2.0)


def test_swarm_env_wrappers_is_there_after_import_swarm_env():
    assert _loaded_after("import swarm_env; swarm_env.wrappers.CBFSafetyFilter") == ""


# ----------------------------------------------------------------------------- the paper condition's one-kernel step
def _paper_pipes(n, gamma, residual, eta, **kw):
    cfg = SwarmConfig(n_robots=n, eta=eta, field="periodic")
    kw = {"batch_size": len(gamma), "gamma": gamma, "condition": "paper", "residual": residual, **kw}
    one, sep = SwarmPipeline(cfg, **kw), SwarmPipeline(cfg, **kw)
    sep._paper_kernel = False
    return one, sep


def _same_steps(one, sep, actions_of, steps):
    """Step both pipelines alike and compare everything a step gives, bit for bit."""
    from swarm_env import _accel
    from swarm_env.core import COLLISION_TOL

    cfg = one.config
    for _ in range(steps):
        actions = actions_of()
        a = one.step(actions)
        b = sep.step(actions)
        assert np.array_equal(one.core.positions, sep.core.positions)
        assert np.array_equal(one.core.velocities, sep.core.velocities)
        assert np.array_equal(a[0], b[0])  # observations
        assert np.array_equal(a[1], b[1])  # rewards
        ta, tb = one.last_transition, sep.last_transition
        assert np.array_equal(ta.u_nominal, tb.u_nominal)
        assert np.array_equal(ta.u_applied, tb.u_applied)
        if one._paper_kernel:  # the kernel's own pair summary of the start state, handed over in prev_pairs
            want = _accel.pair_summary(ta.prev_positions, cfg.k_F, cfg.r_c, cfg.r_v, cfg.r_s - COLLISION_TOL)
            for got, ref in zip(ta.prev_pairs, want):
                assert np.array_equal(got, ref)
        if tb.report is None:
            assert ta.report is None
            continue
        for key in ("u_nominal", "u_safe", "n_active", "n_constraints", "min_h", "feasible", "fallback", "status"):
            assert np.array_equal(getattr(ta.report, key), getattr(tb.report, key)), key
        for key in ("u_nominal", "u_safe", "n_active", "min_h", "status", "intervention"):
            assert np.array_equal(a[4].robot["cbf"][key], b[4].robot["cbf"][key]), key
        assert np.array_equal(a[4].swarm["cbf"]["mean_intervention"], b[4].swarm["cbf"]["mean_intervention"])


@given(
    n=st.sampled_from([2, 5, 20, 36]),
    bsz=st.integers(1, 5),
    seed=st.integers(0, 2**31 - 1),
    spread=st.sampled_from([0.3, 1.0, 2.0]),
    action_size=st.sampled_from([0.0, 0.3, 3.0]),
    eta=st.sampled_from([5.0, 20.0]),
    options=st.sampled_from(
        [{}, {"action_scale": 7.0}, {"filter_options": {"actuator_box": False}}, {"filter_options": {"relaxation_weight": 10.0}}]
    ),
)
@settings(max_examples=30, deadline=None)
def test_the_paper_conditions_one_kernel_step_has_the_bits_of_the_separate_path(n, bsz, seed, spread, action_size, eta, options):
    """Map + filter in one kernel (the paper's condition on small swarms) against the action map, the
    core's pair summary and the filter called one after the other: every swarm filtered or not,
    residual or not, actions up to 3x the scale (the actuator box binds), crowded swarms (collisions,
    relaxed QPs), another action scale, no box, another relaxation weight: the same nominal and safe
    inputs, report, infos, start-state pair summary and trajectory, bit for bit."""
    from swarm_env.cbf import fused

    rng = np.random.default_rng(seed)
    gamma = rng.choice([np.nan, 0.1, 1.0, 5.0, 100.0], size=bsz)
    residual = rng.random(bsz) < 0.7
    one, sep = _paper_pipes(n, gamma, residual, eta, **options)
    assert one._paper_kernel == (fused.AVAILABLE and not np.isnan(gamma).all())
    pos = rng.normal(scale=spread, size=(bsz, n, 2)) * np.sqrt(n)
    vel = rng.normal(scale=0.5, size=(bsz, n, 2))
    for p in (one, sep):
        p.reset(positions=pos, velocities=vel, allow_unsafe=True)  # crowded on purpose
    _same_steps(one, sep, lambda: rng.uniform(-action_size, action_size, size=(bsz, n, 2)), 4)


def test_the_one_kernel_step_on_a_batch_large_enough_for_the_parallel_build():
    """210 swarms x 20 robots (>= PARALLEL_MIN_ROBOTS: numba's parallel build, several chunks of 16
    swarms per thread), a partial reset and a filter change midway: the separate path's bits."""
    from swarm_env import _accel

    rng = np.random.default_rng(5)
    bsz = 210
    assert bsz * 20 >= _accel.PARALLEL_MIN_ROBOTS
    gamma = rng.choice([np.nan, 1.0, 5.0], size=bsz)
    one, sep = _paper_pipes(20, gamma, rng.random(bsz) < 0.8, 20.0, intervention_penalty=0.5)
    for p in (one, sep):
        p.reset(seed=2)
    _same_steps(one, sep, lambda: rng.uniform(-1, 1, size=(bsz, 20, 2)), 3)
    for p in (one, sep):
        p.reset(seed=4, indices=[0, 17, 209])
        p.set_filter(np.where(np.isnan(gamma), 0.5, np.nan), condition="paper")
    sep._paper_kernel = False
    _same_steps(one, sep, lambda: rng.uniform(-1, 1, size=(bsz, 20, 2)), 3)


def test_the_one_kernel_step_refuses_a_nominal_input_or_a_state_that_is_not_finite_and_keeps_the_state():
    one, sep = _paper_pipes(20, np.array([5.0, np.nan]), np.array([True, False]), 20.0)
    for p in (one, sep):
        p.reset(seed=3)
        before = p.core.positions.copy()
        huge = np.zeros((2, 20, 2))
        huge[1, 4, 0] = 1e308  # finite, but 1e308 x action_scale is not: the unfiltered swarm
        with pytest.raises(ValueError, match="finite"), np.errstate(over="ignore"):  # numpy's multiply warns
            p.step(huge)
        huge[1, 4, 0], huge[0, 3, 1] = 0.0, -1e308  # the filtered swarm
        with pytest.raises(ValueError, match="u_nominal must be finite"), np.errstate(over="ignore"):
            p.step(huge)
        assert np.array_equal(p.core.positions, before)
        assert int(p.core.steps[0]) == 0
        p.core.positions[0, 3] = [np.inf, 0.0]  # only an in-place edit of the state gets here
        p.core.cache.clear()
        # the kernel's message; the numpy path meets the NaN force of the inf robot first
        match = "positions and velocities must be finite" if p._paper_kernel else "finite"
        with pytest.raises(ValueError, match=match), np.errstate(invalid="ignore", over="ignore"):
            p.step(np.zeros((2, 20, 2)))


def test_the_sweep_and_only_the_paper_condition_on_small_obstacle_free_swarms_take_the_one_kernel_step():
    from swarm_env.cbf import fused

    if not fused.AVAILABLE:  # without numba every pipeline takes the separate path
        assert not SwarmPipeline(SwarmConfig.paper_case(1), batch_size=2, gamma=1.0, condition="paper")._paper_kernel
        return
    cfg = SwarmConfig.paper_case(1)
    assert SwarmPipeline(cfg, batch_size=2, gamma=[1.0, np.nan], condition="paper")._paper_kernel
    assert not SwarmPipeline(cfg, batch_size=2, gamma=1.0, condition="sampled")._paper_kernel
    assert not SwarmPipeline(cfg, batch_size=2, gamma=1.0, condition=np.array(["paper", "sampled"], dtype=object))._paper_kernel
    disc = (Circle((30.0, 0.0), 1.0),)
    assert not SwarmPipeline(cfg.replace(obstacles=disc), batch_size=1, gamma=1.0, condition="paper")._paper_kernel
    assert not SwarmPipeline(cfg, batch_size=1, gamma=1.0, condition="paper", backend="cvxpy")._paper_kernel
    assert not SwarmPipeline(cfg, batch_size=1, gamma=None)._paper_kernel
    large = cfg.replace(n_robots=300, layout="hexagonal")  # the neighbour-list path
    assert not SwarmPipeline(large, batch_size=1, gamma=1.0, condition="paper")._paper_kernel


@pytest.mark.parametrize(("condition", "gamma"), [("sampled", [0.5, np.nan, 5.0]), ("paper", [1.0, np.nan, 20.0])])
def test_intervention_is_the_steps_own_and_changes_nothing(condition, gamma):
    # the paper condition takes the one-kernel step path when numba is there, the sampled one the separate path;
    # the NaN swarm runs without the filter (0 intervention)
    pipe = SwarmPipeline(SwarmConfig.paper_case(1), task="gap", batch_size=3, gamma=gamma, condition=condition,
                         intervention_penalty=5.0)  # fmt: skip
    twin = SwarmPipeline(SwarmConfig.paper_case(1), task="gap", batch_size=3, gamma=gamma, condition=condition,
                         intervention_penalty=5.0)  # fmt: skip
    pipe.reset(seed=4)
    twin.reset(seed=4)
    rng = np.random.default_rng(0)
    for _ in range(20):
        a = rng.uniform(-3.0, 3.0, size=(3, 20, 2))  # beyond the action space: the filter changes a lot
        before = (pipe.core.positions.copy(), pipe.core.velocities.copy(), pipe.core.steps.copy(), pipe.last_transition)
        rng_state = pipe.np_random.bit_generator.state
        seen = pipe.intervention(a)
        after = (pipe.core.positions, pipe.core.velocities, pipe.core.steps, pipe.last_transition)
        for x, y in zip(before[:3], after[:3], strict=True):
            np.testing.assert_array_equal(x, y)
        assert after[3] is before[3]
        assert pipe.np_random.bit_generator.state == rng_state
        obs, rewards, *_, infos = pipe.step(a)
        obs2, rewards2, *_ = twin.step(a)  # the same step without the probe: bit for bit
        np.testing.assert_array_equal(seen, infos.robot["cbf"]["intervention"])
        np.testing.assert_array_equal(rewards, rewards2)
        np.testing.assert_array_equal(obs, obs2)
        assert np.all(seen[1] == 0.0)
        assert seen.max() > 0.0


def test_a_penalty_reference_counts_only_the_change_beyond_it_and_is_checked():
    kw = {"task": "gap", "batch_size": 2, "gamma": 0.5, "condition": "sampled"}
    cfg = SwarmConfig.paper_case(1)
    free, plain, beyond = (SwarmPipeline(cfg, intervention_penalty=p, **kw) for p in (0.0, 50.0, 50.0))
    for p in (free, plain, beyond):
        p.reset(seed=1)
    rng = np.random.default_rng(1)
    for _ in range(10):
        a, ref = rng.uniform(-2.0, 2.0, size=(2, 2, 20, 2))
        excess = np.maximum(beyond.intervention(a) - beyond.intervention(ref), 0.0)
        _, r_free, *_ = free.step(a, penalty_reference=ref)  # no penalty: the reference changes nothing
        _, r_plain, *_ = plain.step(a)
        _, r_beyond, *_ = beyond.step(a, penalty_reference=ref)
        np.testing.assert_allclose(r_free - r_beyond, 50.0 * excess, atol=1e-9)
        assert np.all(r_beyond >= r_plain - 1e-9)
    with pytest.raises(ValueError, match=r"penalty_reference must have shape \(2, 20, 2\)"):
        free.step(np.zeros((2, 20, 2)), penalty_reference=np.zeros(7))
    with pytest.raises(ValueError, match=r"penalty_reference must be finite \(got NaN or inf\)"):
        beyond.step(np.zeros((2, 20, 2)), penalty_reference=np.full((2, 20, 2), np.nan))


def test_intervention_refuses_bad_actions_and_an_unreset_pipeline():
    pipe = SwarmPipeline(SwarmConfig.paper_case(1), task="gap", batch_size=2, gamma=1.0)
    with pytest.raises(RuntimeError, match=r"intervention\(\) before reset\(\)"):
        pipe.intervention(np.zeros((2, 20, 2)))
    pipe.reset(seed=0)
    with pytest.raises(ValueError, match=r"actions must have shape \(2, 20, 2\)"):
        pipe.intervention(np.zeros((2, 19, 2)))
    with pytest.raises(ValueError, match=r"actions must be finite"):
        pipe.intervention(np.full((2, 20, 2), np.inf))
