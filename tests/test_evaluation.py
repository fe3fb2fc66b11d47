import importlib.util
import json
import math
import time
from pathlib import Path

import gymnasium
import numpy as np
import pandas as pd
import pytest
from numpy.testing import assert_allclose

import swarm_env
from swarm_env import SwarmConfig, _accel
from swarm_env.evaluation import (
    COLUMNS,
    Controller,
    SweepResult,
    frequency_sweep,
    lockin,
    paper_controllers,
    rho_Tf,
    run_duration,
    timeseries,
)
from swarm_env.evaluation.plots import TORN_NOTE
from swarm_env.evaluation.sweep import initial_positions, simulate
from swarm_env.wrappers import CBFSafetyFilter, FrequencyResponseEvaluator


# ----------------------------------------------------------------------------- metrics
def test_rho_Tf_of_a_sinusoid(rng):
    t = np.arange(0, 30, 0.02)
    period = 4.0
    rho = 0.7 + 0.1 * np.sin(2 * np.pi * t / period + 0.3)
    assert rho_Tf(rho, t, period) == pytest.approx(0.2, abs=1e-4)
    # the window is the last period: a transient before it does not count
    rho2 = rho + np.where(t < 20, 5.0, 0.0)
    assert rho_Tf(rho2, t, period) == pytest.approx(0.2, abs=1e-4)
    with pytest.raises(ValueError, match="fewer than 2 samples"):
        rho_Tf(rho, t, period, T_o=100.0)


def test_lockin_recovers_amplitude_and_phase_under_noise(rng):
    t = np.arange(0, 60, 0.02)
    period = 3.0
    rho = 0.8 + 0.05 * np.sin(2 * np.pi * t / period - np.pi / 3) + rng.normal(scale=0.05, size=t.size)
    amp, phase = lockin(rho, t, period)
    assert amp == pytest.approx(0.05, rel=0.1)
    assert phase == pytest.approx(-60.0, abs=6.0)
    # a square wave's first harmonic is 4/pi its amplitude
    sq = np.sign(np.sin(2 * np.pi * t / period + 1e-9))
    assert lockin(sq, t, period)[0] == pytest.approx(4 / np.pi, rel=0.01)


def test_run_duration():
    assert run_duration(1.0) == 30.0
    assert run_duration(20.0) == 60.0
    with pytest.raises(ValueError, match="period"):
        run_duration(0.0)


# ----------------------------------------------------------------------------- the sweep
def _small_sweep(tmp_path, **kw):
    ctrls = paper_controllers([None, 5.0])
    args = {"omegas": [2.0, 6.0], "trials": 2, "seed": 3, "out": tmp_path, "progress": False, "min_time": 4.0}
    args.update(kw)
    return frequency_sweep(ctrls, case=1, **args)


def test_sweep_writes_rows_config_and_resumes(tmp_path, capsys):
    res = _small_sweep(tmp_path)
    df = pd.read_csv(tmp_path / "results.csv")
    assert list(df.columns) == COLUMNS
    assert len(df) == 2 * 2 * 2
    assert set(df["controller"]) == {"none", "gamma=5"}
    assert df.loc[df.controller == "none", "gamma"].isna().all()
    run = json.loads((tmp_path / "run.json").read_text())
    assert run["version"] == swarm_env.__version__
    assert run["seed"] == 3
    assert run["case"] == 1
    assert np.all(df["rho_Tf"] > 0)
    assert np.all(df["min_distance"] > 0)
    assert_allclose(df["period"], 2 * np.pi / df["omega"])

    # an interrupted sweep: drop some rows, rerun, only those are recomputed (and identically)
    df.iloc[:5].to_csv(tmp_path / "results.csv", index=False)
    capsys.readouterr()
    res2 = _small_sweep(tmp_path, progress=True)
    assert "5 of the plan's rows are already there, running the other 3" in capsys.readouterr().err
    df2 = pd.read_csv(tmp_path / "results.csv")
    assert len(df2) == 8
    key = ["controller", "omega", "trial"]
    a = df.sort_values(key).reset_index(drop=True)
    b = df2.sort_values(key).reset_index(drop=True)
    assert_allclose(a["rho_Tf"], b["rho_Tf"], rtol=1e-12)
    assert len(res2.rows) == 8
    assert len(res.rows) == 8

    # nothing left to do: a third run adds no row
    _small_sweep(tmp_path)
    assert len(pd.read_csv(tmp_path / "results.csv")) == 8

    # another configuration in the same folder is refused, not mixed in
    with pytest.raises(ValueError, match="another configuration"):
        _small_sweep(tmp_path, seed=4)


def test_sweep_is_reproducible_and_batched_runs_match_single_runs(tmp_path):
    r1 = _small_sweep(tmp_path / "a").rows
    r2 = _small_sweep(tmp_path / "b", max_batch=1).rows  # one swarm per simulation
    key = ["controller", "omega", "trial"]
    assert_allclose(r1.sort_values(key)["rho_Tf"].to_numpy(), r2.sort_values(key)["rho_Tf"].to_numpy(), rtol=1e-10)


def test_results_object(tmp_path):
    res = _small_sweep(tmp_path)
    none = res["none"]
    omega, rho = none  # unpacks like python-control's responses
    assert_allclose(omega, [2.0, 6.0])
    assert none.trials.tolist() == [2, 2]
    assert [r.name for r in res] == ["none", "gamma=5"]
    res.plot(tmp_path / "fr.png")
    assert (tmp_path / "fr.png").stat().st_size > 10_000
    res.to_json(tmp_path / "r.json")
    assert len(json.loads((tmp_path / "r.json").read_text())["rows"]) == 8
    again = SweepResult.read(tmp_path)
    assert len(again.rows) == 8
    assert again.config["seed"] == 3
    with pytest.raises(KeyError, match="have"):
        res["gamma=7"]


def test_cbf_suppresses_deformation_at_small_gamma_and_keeps_r_s():
    """The paper's qualitative claim in small: gamma = 0.1 strongly damps rho's response; gamma = 5 does not."""
    ctrls = paper_controllers([None, 0.1, 5.0])
    res = frequency_sweep(ctrls, case=1, omegas=[1.0], trials=2, progress=False)
    r = {x.name: x for x in res}
    assert r["gamma=0.1"].rho_Tf[0] < 0.5 * r["none"].rho_Tf[0]
    assert r["gamma=5"].rho_Tf[0] > 0.6 * r["none"].rho_Tf[0]
    assert r["none"].min_distance[0] < 0.8  # the base model alone breaks r_s ...
    assert r["gamma=5"].min_distance[0] >= 0.8 - 1e-3  # ... the filter keeps it


def test_policy_callables_and_input_validation(tmp_path):
    def freeze(obs):  # a user's controller: every robot brakes
        return -20.0 * obs[..., 0:2].astype(np.float64)

    res = frequency_sweep(
        {"freeze": freeze, "freeze+cbf": {"policy": freeze, "gamma": 5.0}},
        omegas=[6.0],
        trials=1,
        progress=False,
        min_time=3.0,
    )
    assert res["freeze"].rho_Tf[0] < 1e-9  # nothing moves
    assert res["freeze+cbf"].gamma == 5.0
    base = frequency_sweep({"b": "base+cbf"}, omegas=[6.0], trials=1, progress=False, min_time=3.0)
    assert base["b"].gamma == 5.0
    with pytest.raises(ValueError, match="trials"):
        frequency_sweep(omegas=[1.0], trials=0)
    with pytest.raises(ValueError, match="omegas"):
        frequency_sweep(omegas=[-1.0], trials=1)
    with pytest.raises(TypeError, match="unknown keys"):
        frequency_sweep({"x": {"policy": "base", "gama": 1.0}}, omegas=[1.0], trials=1)
    with pytest.raises(TypeError, match="policy"):
        Controller("bad", policy=3)
    with pytest.raises(TypeError, match="gamma"):
        Controller("bad", gamma=True)
    with pytest.raises(TypeError, match="SwarmConfig"):
        frequency_sweep(omegas=[1.0], trials=1, etaa=3.0)


def test_timeseries_frame():
    df = timeseries(paper_controllers([None, 5.0]), case=1, period=8.0, duration=2.0)
    assert set(df.columns) >= {"controller", "t", "rho", "min_distance"}
    assert len(df) == 2 * 101


# ----------------------------------------------------------------------------- evaluator wrapper
def test_evaluator_matches_the_batched_sweep():
    """The wrapper around the PettingZoo env + CBF and the batched engine measure the same thing."""
    cfg = SwarmConfig.paper_case(1, max_steps=int(run_duration(2.0) / 0.02))
    env = FrequencyResponseEvaluator(CBFSafetyFilter(swarm_env.parallel_env(cfg), gamma=5.0, condition="paper"), period=2.0)
    obs, infos = env.reset(seed=0)
    pos0 = initial_positions(cfg, 0, 0)
    env.unwrapped.core.set_state(pos0[None], 0.0, time=0.0)
    ref = env.unwrapped.reference_actions()
    infos = {a: {"reference_action": ref[i]} for i, a in enumerate(env.agents)}
    env._clear()
    env._record()
    policy = swarm_env.BaseModelPolicy()
    while env.agents:
        obs, _, _, _, infos = env.step(policy(obs, infos))
    fr = infos["robot_0"]["frequency_response"]
    trace = simulate(cfg, [Controller("g5", "base", 5.0)], np.array([2.0]), pos0[None], cfg.max_steps)
    assert fr["rho_Tf"] == pytest.approx(rho_Tf(trace.rho[0], trace.t, 2.0), rel=1e-9)
    assert fr["min_distance"] == pytest.approx(trace.min_distance[0].min(), rel=1e-9)
    assert fr["omega"] == pytest.approx(math.pi)


def test_evaluator_on_the_gymnasium_env():
    env = gymnasium.make("SwarmCBF-v0", gamma=5.0, max_episode_steps=1500)
    env = FrequencyResponseEvaluator(env, period=1.0)
    obs, info = env.reset(seed=0)
    done = False
    while not done:
        obs, r, term, trunc, info = env.step(info["reference_action"])
        done = term or trunc
    fr = info["frequency_response"]
    assert fr["rho_Tf"] > 0
    assert fr["min_distance"] > 0.79


def test_evaluator_validation():
    with pytest.raises(ValueError, match="period"):
        FrequencyResponseEvaluator(swarm_env.parallel_env(), period=-1.0)
    with pytest.raises(ValueError, match="shorter than one forcing period"):
        FrequencyResponseEvaluator(swarm_env.parallel_env(max_episode_steps=10), period=2.0)
    with pytest.warns(UserWarning, match="transients"):
        FrequencyResponseEvaluator(swarm_env.parallel_env(max_episode_steps=200), period=2.0)
    with pytest.raises(TypeError, match="swarm_env env"):
        FrequencyResponseEvaluator(object(), period=2.0)
    with pytest.raises(TypeError, match="frequency_sweep"):
        FrequencyResponseEvaluator(
            gymnasium.make_vec("SwarmCBF-v0", num_envs=2, vectorization_mode="vector_entry_point"), period=2.0
        )
    import warnings

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        FrequencyResponseEvaluator(swarm_env.parallel_env(max_episode_steps=200), period=2.0)
    assert len([w for w in caught if "transients" in str(w.message)]) == 1  # __init__ runs once
    FrequencyResponseEvaluator(swarm_env.parallel_env(), period=np.float32(2.0))  # numpy scalars are numbers


def test_saved_sb3_model_as_a_shared_per_robot_policy(tmp_path):
    """A saved stable-baselines3 model (one policy for all robots) evaluated behind the filter."""
    pytest.importorskip("stable_baselines3")
    from stable_baselines3 import PPO

    from swarm_env.evaluation import SB3Policy

    par = swarm_env.parallel_env()
    obs_space = par.observation_space("robot_0")

    class OneRobot(gymnasium.Env):  # the per-robot spaces the model was (would be) trained on
        observation_space = obs_space
        action_space = gymnasium.spaces.Box(-1.0, 1.0, (2,), np.float32)

        def reset(self, *, seed=None, options=None):
            super().reset(seed=seed)
            return np.zeros(obs_space.shape, np.float32), {}

        def step(self, action):
            return np.zeros(obs_space.shape, np.float32), 0.0, False, True, {}

    PPO("MlpPolicy", OneRobot(), seed=0, device="cpu").save(tmp_path / "ppo")
    central_env = gymnasium.make("SwarmCBF-v0", gamma=None)
    PPO("MlpPolicy", central_env, seed=0, device="cpu").save(tmp_path / "central")
    policy = SB3Policy(str(tmp_path / "ppo.zip"))
    path = str(tmp_path / "central.zip")
    res = frequency_sweep(
        {"ppo+cbf": {"policy": policy, "gamma": 5.0}, "central+cbf": {"policy": path, "gamma": 5.0}, "central": path},
        omegas=[3.0],
        trials=1,
        progress=False,
        min_time=3.0,
    )
    for name in ("ppo+cbf", "central+cbf"):
        assert np.isfinite(res[name].rho_Tf[0])
        assert res[name].min_distance[0] >= par.config.r_s - 1e-3
    run = res.config["controllers"]
    assert any("SB3Policy(" in c["policy"] and "central.zip)@" in c["policy"] for c in run)  # path and content hash
    with pytest.raises(FileNotFoundError, match="no saved model"):
        frequency_sweep({"x": str(tmp_path / "missing.zip")}, omegas=[3.0], trials=1, progress=False)
    with pytest.raises(ValueError, match="algo"):
        SB3Policy(str(tmp_path / "ppo.zip"), algo="NotAnAlgo")


def test_window_offset_reading(tmp_path):
    """rho_Tf with the window one period earlier equals eq. (20) evaluated there on the raw trace."""
    ctrl = [Controller("none", "base", None)]
    res = frequency_sweep(ctrl, omegas=[3.0], trials=1, progress=False, window_offset=1.0)
    cfg = SwarmConfig.paper_case(1)
    period = 2 * np.pi / 3.0
    steps = int(np.ceil(run_duration(period) / cfg.T_c - 1e-9))
    trace = simulate(cfg, ctrl, np.array([period]), initial_positions(cfg, 0, 0)[None], steps)
    expected = rho_Tf(trace.rho[0], trace.t, period, T_o=trace.t[-1] - 1.5 * period)
    assert res["none"].rho_Tf[0] == pytest.approx(expected, rel=1e-12)
    with pytest.raises(ValueError, match="window_offset"):
        frequency_sweep(ctrl, omegas=[3.0], trials=1, window_offset=2.5)


def test_sweep_on_an_executor_matches_the_serial_sweep(tmp_path):
    """Batches as executor tasks (the Dask path uses the same submit/as_completed contract)."""
    from concurrent.futures import ThreadPoolExecutor

    serial = _small_sweep(tmp_path / "serial", max_batch=3).rows
    with ThreadPoolExecutor(max_workers=2) as pool:
        par = _small_sweep(tmp_path / "pool", max_batch=3, executor=pool).rows
    key = ["controller", "omega", "trial"]
    a, b = serial.sort_values(key).reset_index(drop=True), par.sort_values(key).reset_index(drop=True)
    assert_allclose(a["rho_Tf"], b["rho_Tf"], rtol=1e-12)
    assert len(pd.read_csv(tmp_path / "pool" / "results.csv")) == len(serial)


def test_sweep_on_worker_processes_gives_the_serial_rows_bit_for_bit(tmp_path):
    from swarm_env.evaluation import WorkerPool

    key = ["controller", "omega", "trial"]
    serial = _small_sweep(tmp_path / "serial", max_batch=3).rows.sort_values(key).reset_index(drop=True)
    par = _small_sweep(tmp_path / "workers", max_batch=3, workers=2).rows.sort_values(key).reset_index(drop=True)
    pd.testing.assert_frame_equal(serial, par, check_exact=True)
    on_disk = pd.read_csv(tmp_path / "workers" / "results.csv").sort_values(key).reset_index(drop=True)
    assert len(on_disk) == len(serial)
    # one pool for several sweeps (as the CLI runs the cases), and a resume on it computes nothing new
    (tmp_path / "workers" / "results.csv").write_text("".join(open(tmp_path / "workers" / "results.csv").readlines()[:4]))
    with WorkerPool(2) as pool:
        again = _small_sweep(tmp_path / "workers", max_batch=3, executor=pool).rows.sort_values(key).reset_index(drop=True)
        other = _small_sweep(tmp_path / "other", max_batch=3, executor=pool).rows.sort_values(key).reset_index(drop=True)
    pd.testing.assert_frame_equal(serial, again, check_exact=True)
    pd.testing.assert_frame_equal(serial, other, check_exact=True)


@pytest.mark.parametrize("workers", [0, -1, 1.5, True, "2"])
def test_sweep_refuses_bad_worker_counts(workers, tmp_path):
    with pytest.raises(ValueError, match="workers must be an int >= 1"):
        _small_sweep(tmp_path, workers=workers)
    assert not (tmp_path / "results.csv").exists()


def test_sweep_refuses_workers_with_an_executor(tmp_path):
    from concurrent.futures import ThreadPoolExecutor

    with ThreadPoolExecutor(1) as pool, pytest.raises(ValueError, match="not both"):
        _small_sweep(tmp_path, workers=2, executor=pool)


def test_an_interrupted_worker_pool_stops_its_processes():
    from swarm_env.evaluation import WorkerPool

    with pytest.raises(KeyboardInterrupt), WorkerPool(2) as pool:
        fut = pool.submit(time.sleep, 60)
        procs = list(pool.executor._processes.values())
        raise KeyboardInterrupt
    assert fut.cancelled() or fut.done()
    assert procs and all(not p.is_alive() for p in procs)


def test_sweep_on_a_dask_cluster(tmp_path):
    distributed = pytest.importorskip("distributed")
    serial = _small_sweep(tmp_path / "serial", max_batch=4).rows
    with distributed.LocalCluster(n_workers=1, threads_per_worker=2, processes=False, dashboard_address=":0") as cluster:
        with distributed.Client(cluster) as client:
            rows = _small_sweep(tmp_path / "dask", max_batch=4, executor=client).rows
    key = ["controller", "omega", "trial"]
    assert_allclose(serial.sort_values(key)["rho_Tf"].to_numpy(), rows.sort_values(key)["rho_Tf"].to_numpy(), rtol=1e-12)


def test_resume_refuses_a_renamed_controller(tmp_path):
    frequency_sweep({"mine": {"gamma": 0.1}}, omegas=[6.0], trials=1, out=tmp_path, progress=False, min_time=3.0)
    with pytest.raises(ValueError, match="different controller named 'mine'"):
        frequency_sweep({"mine": {"gamma": 20.0}}, omegas=[6.0], trials=1, out=tmp_path, progress=False, min_time=3.0)
    # adding another controller to the same folder is fine and keeps both in run.json
    frequency_sweep({"other": {"gamma": 20.0}}, omegas=[6.0], trials=1, out=tmp_path, progress=False, min_time=3.0)
    run = json.loads((tmp_path / "run.json").read_text())
    assert {c["name"] for c in run["controllers"]} == {"mine", "other"}


def test_phase_is_averaged_on_the_circle():
    rows = pd.DataFrame(
        [
            {
                "controller": "x",
                "gamma": None,
                "omega": 1.0,
                "period": 6.28,
                "trial": k,
                "rho_Tf": 1.0,
                "gain": 1.0,
                "phase": ph,
                "min_distance": 1.0,
                "max_extent": 1.0,
                "fallback_fraction": 0.0,
            }
            for k, ph in enumerate([179.0, -179.0])
        ]
    )
    assert abs(SweepResult(rows).responses[0].phase[0]) == pytest.approx(180.0)


def test_single_responses_export_and_plot_together(tmp_path):
    from swarm_env.evaluation import plot_together

    res = _small_sweep(tmp_path)
    none = res["none"]
    none.to_csv(tmp_path / "none.csv")
    assert len(pd.read_csv(tmp_path / "none.csv")) == 2
    none.to_json(tmp_path / "none.json")
    assert len(json.loads((tmp_path / "none.json").read_text())) == 2
    fig = plot_together([none, res["gamma=5"], res], path=tmp_path / "both.png")
    assert (tmp_path / "both.png").exists()
    assert fig is not None
    with pytest.raises(TypeError, match="FrequencyResponse"):
        plot_together([1])


def test_gamma_100_trajectories_are_chaotic_gamma_5_are_not():
    """gamma T_c = 2: a 1e-12 m change of the initial state changes rho(t) at the percent level, so
    gamma = 100 results differ between mathematically equal implementations; gamma = 5 does not."""
    cfg = SwarmConfig.paper_case(1)
    p0 = initial_positions(cfg, 0, 0)[None]
    period = 2 * np.pi
    diffs = {}
    for g in (5.0, 100.0):
        a = simulate(cfg, [Controller("x", "base", g)], np.array([period]), p0, 1500)
        b = simulate(cfg, [Controller("x", "base", g)], np.array([period]), p0 + 1e-12, 1500)
        diffs[g] = np.abs(a.rho - b.rho).max()
    assert diffs[5.0] < 1e-9
    assert diffs[100.0] > 1e-3


def test_sweep_uses_the_configured_periodic_field_and_refuses_others():
    from swarm_env import PeriodicField

    ctrl = [Controller("none", "base", None)]
    cfg = SwarmConfig.paper_case(1, normalize_gradient=False)
    small = frequency_sweep(ctrl, case=cfg, omegas=[3.0], trials=1, progress=False)
    big_obj = frequency_sweep(ctrl, case=cfg.replace(field=PeriodicField(amplitude=5.0)), omegas=[3.0], trials=1, progress=False)
    big_a = frequency_sweep(ctrl, case=cfg.replace(A=5.0), omegas=[3.0], trials=1, progress=False)
    assert big_obj["none"].rho_Tf[0] == pytest.approx(big_a["none"].rho_Tf[0], rel=1e-12)
    assert big_obj["none"].rho_Tf[0] > 3 * small["none"].rho_Tf[0]
    with pytest.raises(ValueError, match="periodic field"):
        frequency_sweep(ctrl, case=SwarmConfig(field="source"), omegas=[3.0], trials=1, progress=False)


def test_resume_after_a_cut_last_line(tmp_path):
    res = _small_sweep(tmp_path)
    text = (tmp_path / "results.csv").read_text()
    lines = text.splitlines(keepends=True)
    (tmp_path / "results.csv").write_text("".join(lines[:5]) + lines[5][: len(lines[5]) // 2])  # killed mid-write
    res2 = _small_sweep(tmp_path)
    df = pd.read_csv(tmp_path / "results.csv")
    assert len(df) == len(res.rows) == len(res2.rows)
    assert not df.isna()[["rho_Tf", "trial"]].any().any()
    key = ["controller", "omega", "trial"]
    assert_allclose(df.sort_values(key)["rho_Tf"].to_numpy(), res.rows.sort_values(key)["rho_Tf"].to_numpy(), rtol=1e-12)
    run = json.loads((tmp_path / "run.json").read_text())
    assert run["last_run_wall_time_s"] >= 0
    assert run["numpy"] == np.__version__


def test_more_input_checks(tmp_path):
    with pytest.raises(ValueError, match="distinct"):
        frequency_sweep(omegas=[1.0, 1.0], trials=1, progress=False)
    with pytest.raises(ValueError, match="seed"):
        frequency_sweep(omegas=[1.0], trials=1, seed=None, progress=False)
    with pytest.raises(ValueError, match="backend"):
        frequency_sweep(omegas=[1.0], trials=1, backend="osqp", progress=False)
    # numpy scalars and arrays are fine; u_max=None runs the filter without the actuator box
    res = frequency_sweep(
        paper_controllers([5.0]), omegas=np.array([6.0]), trials=np.int64(1), progress=False, min_time=3.0, u_max=None
    )
    assert res["gamma=5"].min_distance[0] >= 0.8 - 1e-3
    _small_sweep(tmp_path)
    with pytest.raises(ValueError, match=r"another configuration \(seed: 3 there, 9 now\)"):
        _small_sweep(tmp_path, seed=9)


def test_sweep_json_is_valid(tmp_path):
    res = _small_sweep(tmp_path)
    res.to_json(tmp_path / "r.json")
    rows = json.loads((tmp_path / "r.json").read_text())["rows"]  # strict parser: NaN would fail
    assert any(r["gamma"] is None for r in rows)


# ----------------------------------------------------------------------------- same numbers as before the pipeline
@pytest.mark.skipif(not _accel.HAVE_NUMBA, reason="the reference CSV was made with the numba kernels (numpy rounds differently)")
def test_a_slice_of_the_case_1_sweep_is_bit_identical_to_the_reference(tmp_path):
    """tests/data/case1_slice.csv was written by the sweep before the control pipeline existed (commit
    4d4f7c2); the sweep through the pipeline must write the same numbers, to the last digit (the file
    has one column more now: ``condition``)."""
    frequency_sweep(
        paper_controllers([None, 0.5, 5.0, 100.0]),
        case=1,
        omegas=[0.3, 1.0, 3.0],
        trials=2,
        progress=False,
        min_time=12.0,
        out=tmp_path,
    )
    import csv

    def table(path):
        with open(path, newline="") as fh:
            return list(csv.DictReader(fh))

    reference = table(Path(__file__).parent / "data" / "case1_slice.csv")
    rows = table(tmp_path / "results.csv")
    assert len(rows) == len(reference) == 24
    from _lockin import same_cell  # every simulated number as the same text; gain and phase within 1e-10

    for got, want in zip(rows, reference):
        assert [k for k in want if not same_cell(k, got[k], want[k])] == [], (got, want)
        assert got["condition"] == ("paper" if want["gamma"] else "")


def test_fragmented_runs_are_flagged_and_left_out_of_the_means(tmp_path):
    """Case 3 tears apart under the slow literal field (omega = 0.1); at omega = 3 it stays together."""
    res = frequency_sweep(paper_controllers([None]), case=3, omegas=[0.1, 3.0], trials=2, progress=False, out=tmp_path)
    frag = res.rows.groupby("omega")["fragmented"].all()
    assert frag[0.1]
    assert not res.rows[res.rows["omega"] == 3.0]["fragmented"].any()
    assert res.n_fragmented == 2
    assert list(res["none"].omega) == [3.0]  # the torn runs are not averaged into the response
    assert "leaving out 2 runs" in res.summary_markdown()
    again = SweepResult.read(tmp_path)  # read back from the CSV
    assert again.n_fragmented == 2


def test_resume_refuses_a_retrained_model_a_changed_callable_and_foreign_folders(tmp_path):
    """Provenance: rows resume only for the same configuration, model content and callable version."""
    import warnings

    def policy(obs):
        return np.zeros(obs.shape[:2] + (2,))

    kw = {"omegas": [3.0], "trials": 1, "progress": False, "min_time": 3.0}
    frequency_sweep({"p": Controller("p", policy, None, version="v1")}, out=tmp_path / "a", **kw)
    frequency_sweep({"p": Controller("p", policy, None, version="v1")}, out=tmp_path / "a", **kw)  # same: resumes
    with pytest.raises(ValueError, match="different controller named 'p'"):
        frequency_sweep({"p": Controller("p", policy, None, version="v2")}, out=tmp_path / "a", **kw)
    with pytest.raises(ValueError, match="version="):
        frequency_sweep({"p": Controller("p", policy, None)}, out=tmp_path / "b", **kw)
        frequency_sweep({"p": Controller("p", policy, None)}, out=tmp_path / "b", **kw)
    (tmp_path / "a" / "run.json").unlink()
    with pytest.raises(ValueError, match=r"without run\.json"):
        frequency_sweep(paper_controllers([None]), out=tmp_path / "a", **kw)
    # damaged rows are dropped and recomputed
    out = tmp_path / "c"
    res = frequency_sweep(paper_controllers([None, 5.0]), out=out, **kw)
    lines = (out / "results.csv").read_text().splitlines(keepends=True)
    lines[1] = lines[1].replace(lines[1].split(",")[6], "abc", 1)  # a non-numeric rho_Tf
    (out / "results.csv").write_text("".join(lines[:2] + lines[2:]) + "none,,truncated\n")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        again = frequency_sweep(paper_controllers([None, 5.0]), out=out, **kw)
    assert any("damaged rows dropped" in str(w.message) for w in caught)
    assert len(again.rows) == len(res.rows) == 2
    assert np.allclose(sorted(again.rows["rho_Tf"]), sorted(res.rows["rho_Tf"]))
    (tmp_path / "d").mkdir()
    (tmp_path / "d" / "run.json").write_text("[1, 2]")
    with pytest.raises(ValueError, match="not a JSON object"):
        frequency_sweep(paper_controllers([None]), out=tmp_path / "d", **kw)


def test_a_second_concurrent_sweep_into_one_folder_is_refused(tmp_path):
    from swarm_env.evaluation.sweep import _lock

    held = _lock(tmp_path)
    try:
        with pytest.raises(ValueError, match="another sweep is writing"):
            frequency_sweep(paper_controllers([None]), omegas=[3.0], trials=1, progress=False, min_time=3.0, out=tmp_path)
    finally:
        held.close()


def test_fragmented_means_torn_over_the_whole_window_not_split_at_one_instant():
    """Case 1 at 0.518 rad/s without CBF: the grid's columns part beyond r_v while stretched and close
    up while squeezed. Checked one instant at a time the graph is split at some instants; the union
    over the window's instants is connected, so the run is not fragmented."""
    from swarm_env.evaluation.sweep import FRAGMENT_CHECKS, initial_positions
    from swarm_env.policies import resolve_controllers

    config = SwarmConfig.paper_case(1)
    period = 2 * np.pi / 0.517947
    steps = int(np.ceil(3 * period / config.T_c))
    t_end = steps * config.T_c
    idx = np.clip(np.round(np.linspace(t_end - period, t_end, FRAGMENT_CHECKS) / config.T_c).astype(int), 0, steps)
    masks = np.zeros((FRAGMENT_CHECKS + 1, steps + 1), dtype=bool)
    for k, i in enumerate(idx):
        masks[k, i] = True  # swarm k: the graph at one instant
    masks[-1, idx] = True  # the last swarm: the union over all of them
    ctrls = resolve_controllers({"none": {"gamma": None}}) * (FRAGMENT_CHECKS + 1)
    pos0 = np.broadcast_to(initial_positions(config, 0, 0), (FRAGMENT_CHECKS + 1, config.n_robots, 2))
    trace = simulate(config, ctrls, np.full(FRAGMENT_CHECKS + 1, period), pos0, steps, check_connectivity=masks)
    assert trace.fragmented[:-1].any()  # split at some single instants
    assert not trace.fragmented[:-1].all()
    assert not trace.fragmented[-1]  # but together over the window: one swarm


def test_resume_refuses_rows_written_with_another_meaning_of_the_columns(tmp_path):
    args = dict(omegas=[6.0], trials=1, progress=False, min_time=3.0, out=tmp_path)
    frequency_sweep(paper_controllers([None]), case=1, **args)
    info = json.loads((tmp_path / "run.json").read_text())
    del info["rows_version"]  # a folder from before the version existed: version 1
    (tmp_path / "run.json").write_text(json.dumps(info))
    with pytest.raises(ValueError, match="rows_version: 1 there, 2 now"):
        frequency_sweep(paper_controllers([None]), case=1, **args)


@pytest.mark.parametrize(
    ("kind", "steps", "pair_passes"),
    [
        ("base", 40, 2),  # the paper kernel's steps hand over their start state's pairs: 2 passes outside them
        ("policy", 40, 2),  # a non-residual policy behind the paper kernel: the same
        ("policy, no filter", 40, 41),  # nothing in the step computes the pairs: one pass after each step
        ("base", 1, 2),
        ("base", 0, 1),
    ],
)
def test_simulate_takes_each_states_min_distance_from_the_step_that_starts_there(kind, steps, pair_passes, monkeypatch):
    """The sweep's minimum distances, taken from the pair summary a step computes for its start state
    (Transition.prev_pairs), are the core's min_distance() after every step, bit for bit; a batch
    whose steps compute no pair summary records them after each step instead."""
    from swarm_env.pipeline import SwarmPipeline
    from swarm_env.tasks import PeriodicTask, forcing_field

    cfg = SwarmConfig.paper_case(1)
    periods = np.array([4.0, 8.0, 3.0])
    gammas = [None, None, None] if "no filter" in kind else [None, 1.0, 5.0]
    residual = kind == "base"
    if residual:
        ctrls = [Controller(f"g{g}", gamma=g) for g in gammas]
    else:
        ctrls = [Controller(f"g{g}", policy=lambda obs: np.full(obs.shape[:2] + (2,), 0.2), gamma=g) for g in gammas]
    pos0 = np.stack([initial_positions(cfg, 0, tr) for tr in range(3)])
    passes = []
    real = _accel.pair_summary
    monkeypatch.setattr(_accel, "pair_summary", lambda *a: passes.append(1) or real(*a))
    trace = simulate(cfg, ctrls, periods, pos0, steps, condition="paper")
    if _accel.HAVE_NUMBA:
        assert len(passes) == pair_passes
    monkeypatch.setattr(_accel, "pair_summary", real)
    g = np.array([np.nan if x is None else x for x in gammas])
    pipe = SwarmPipeline(
        cfg.replace(field=forcing_field(cfg, periods, None, None)),
        PeriodicTask(),
        batch_size=3,
        gamma=None if np.isnan(g).all() else g,
        residual=np.array([residual] * 3),
        condition="paper",
    )
    pipe.reset(positions=pos0)
    want = [pipe.core.min_distance()]
    for _ in range(steps):
        pipe.advance(np.zeros((3, 20, 2)) if residual else np.full((3, 20, 2), 0.2))
        want.append(pipe.core.min_distance())
    assert np.array_equal(trace.min_distance, np.array(want).T)


def test_a_controller_whose_every_run_tore_stays_in_the_summary_and_the_plot_title():
    import pandas as pd

    from swarm_env.evaluation import SweepResult

    rows = []
    for name, gamma, torn in (("none", None, False), ("ppo", 5.0, True)):
        for omega in (1.0, 3.0):
            for trial in range(2):
                rows.append({"controller": name, "gamma": gamma, "condition": None, "omega": omega, "period": 6.28 / omega,
                             "trial": trial, "rho_Tf": 0.1, "gain": 0.1, "phase": 0.0, "min_distance": 0.9,
                             "max_extent": 3.0, "fallback_fraction": 0.0, "fragmented": torn})  # fmt: skip
    res = SweepResult(pd.DataFrame(rows), {"r_s": 0.8})
    assert res.fragmented_by_controller == {"ppo": 4}
    summary = res.summary_markdown()
    assert "| omega | none | ppo |" in summary
    assert summary.count("| torn (2/2) |") == 2
    fig = res.plot(title="t")
    assert "torn throughout: ppo" in fig._suptitle.get_text()


def _scatter(obs):
    """Each robot pushes at full force away from the neighbours it sees (the mean of their relative
    positions, entries 4 + 5 k and 5 + 5 k, masked by 8 + 5 k): the swarm tears in every run."""
    k = SwarmConfig.paper_case(1).n_neighbors
    nb = obs[..., 4 : 4 + 5 * k].reshape(*obs.shape[:2], k, 5)
    away = -(nb[..., :2] * nb[..., 4:5]).sum(axis=2)
    norm = np.linalg.norm(away, axis=-1, keepdims=True)
    return np.where(norm > 0, away / np.maximum(norm, 1e-9), 0.0)


def _legend(fig):
    return [t.get_text() for t in fig.axes[0].get_legend().get_texts()]


def _torn_marks(ax):
    """The x markers mark_torn drew on ``ax``: their omegas."""
    return sorted(float(w) for line in ax.lines if line.get_marker() == "x" for w in line.get_xdata())


def test_a_sweep_whose_controller_tears_in_every_run_shows_it_torn_in_the_summary_the_legend_and_the_warning():
    ctrls = {**paper_controllers([None]), "scatter": Controller("scatter", _scatter, version="1")}
    res = frequency_sweep(ctrls, case=1, omegas=[3.0, 6.0], trials=2, progress=False, min_time=3.0)
    assert res.fragmented_by_controller == {"scatter": 4}
    summary = res.summary_markdown()
    assert "| omega | none | scatter |" in summary
    assert summary.count(" | torn (2/2) |") == 2  # the scatter column, at both omegas
    assert "fragmented: scatter 4/4;" in summary
    fig = res.plot(title="t")
    assert _legend(fig) == ["none", "scatter (torn: 4/4 runs)"]
    assert all(_torn_marks(ax) == [3.0, 6.0] for ax in fig.axes)  # one x per torn omega, in every panel
    assert "scatter: 4 of 4 runs, torn at every frequency" in res.fragmented_warning()
    with pytest.raises(KeyError, match=r"scatter \(torn: 4/4 runs\), torn at every frequency"):
        res["scatter"]
    from swarm_env.evaluation import plot_together

    assert "scatter (torn: 4/4 runs)" in _legend(plot_together([res]))


def _rows(torn_at):
    """Two trials of no CBF and of 'ppo' at omegas 1 and 3; ``torn_at``: {omega: ppo trials that tore}."""
    rows = []
    for name, gamma in (("none", None), ("ppo", 5.0)):
        for omega in (1.0, 3.0):
            for trial in range(2):
                torn = name == "ppo" and trial < torn_at.get(omega, 0)
                rows.append({"controller": name, "gamma": gamma, "condition": None, "omega": omega, "period": 6.28 / omega,
                             "trial": trial, "rho_Tf": 0.1, "gain": 0.1, "phase": 0.0, "min_distance": 0.9,
                             "max_extent": 3.0, "fallback_fraction": 0.0, "fragmented": torn})  # fmt: skip
    return SweepResult(pd.DataFrame(rows), {"r_s": 0.8})


def test_a_controller_torn_at_some_frequencies_keeps_its_curve_and_marks_the_torn_ones():
    res = _rows({1.0: 2, 3.0: 1})  # at omega 1 both trials tore (torn), at 3 one of two (counts)
    assert res.torn_cells == {"ppo": [1.0]}
    assert "| 1 | 0.1 | torn (2/2) |" in res.summary_markdown()
    assert "| 3 | 0.1 | 0.1 |" in res.summary_markdown()
    fig = res.plot()
    assert _legend(fig) == ["none", "ppo (torn: 3/4 runs)"]
    assert _torn_marks(fig.axes[0]) == [1.0]
    assert "ppo: 3 of 4 runs, torn at 1 of 2 frequencies" in res.fragmented_warning()


def test_nothing_is_marked_torn_where_nothing_tore_and_a_torn_run_alone_leaves_the_plot_as_it_was():
    for res in (_rows({}), _rows({3.0: 1})):  # no run torn; one run torn in a cell that still counts
        fig = res.plot()
        assert _legend(fig) == ["none", "ppo"]
        assert _torn_marks(fig.axes[0]) == []
        assert "| torn (" not in res.summary_markdown()
        assert TORN_NOTE not in (fig._suptitle.get_text() if fig._suptitle else "")
    assert _rows({}).fragmented_warning() == ""


@pytest.mark.skipif(importlib.util.find_spec("stable_baselines3") is None, reason="loading the PPO model needs SB3")
def test_swarm_env_sweep_shows_the_gap_trained_ppo_torn_and_names_it_in_the_warning(tmp_path, capsys):
    """The report's case: a gap-task PPO, swept under the periodic field it never saw, tears."""
    from swarm_env.cli import main

    ppo = Path(__file__).resolve().parent / "data" / "gap-ppo-v0"  # a PPO trained on the gap task by swarm-env 0.1.0
    argv = ["sweep", "--policy", f"ppo={ppo}", "--gammas", "none", "--omegas", "6", "--trials", "1",
            "--out", str(tmp_path), "--no-progress", "--workers", "1"]  # fmt: skip
    with pytest.warns(UserWarning, match="trained on the 'gap' task"):
        assert main(argv) == 0
    import re

    assert re.search(r"\| 6 \| 0\.0\d+ \| torn \(1/1\) \|", (tmp_path / "summary.md").read_text())
    err = capsys.readouterr().err
    assert "warning: 1 of 2 runs fragmented (ppo: 1 of 1 runs, torn at every frequency (no curve))" in err
    assert _legend(SweepResult.read(tmp_path).plot()) == ["none", "ppo (torn: 1/1 runs)"]


def test_run_json_describes_the_field_and_obstacles_plainly_and_old_folders_still_resume(tmp_path):
    import json

    from swarm_env.evaluation import frequency_sweep, paper_controllers

    kw = {"case": 1, "omegas": [3.0], "trials": 1, "progress": False, "min_time": 2.1, "min_periods": 1, "out": tmp_path}
    frequency_sweep(paper_controllers([None]), **kw)
    info = json.loads((tmp_path / "run.json").read_text())
    assert info["swarm_config"]["field"] == "periodic" and info["swarm_config"]["obstacles"] == []
    info["swarm_config"]["field"], info["swarm_config"]["obstacles"] = "'periodic'", "()"  # as older versions wrote it
    (tmp_path / "run.json").write_text(json.dumps(info))
    res = frequency_sweep(paper_controllers([None]), **{**kw, "trials": 2})
    assert len(res.rows) == 2
    assert json.loads((tmp_path / "run.json").read_text())["swarm_config"]["field"] == "periodic"
    assert not (tmp_path / ".sweep.lock").exists()
    info = json.loads((tmp_path / "run.json").read_text())
    info["swarm_config"]["field"] = "'source'"
    (tmp_path / "run.json").write_text(json.dumps(info))
    with pytest.raises(ValueError, match="another configuration"):
        frequency_sweep(paper_controllers([None]), **kw)


def test_the_sweep_warns_for_a_trained_policy_from_another_task():
    from swarm_env.evaluation.sweep.plan import sweep_controllers
    from swarm_env.policies import Controller

    class GapPolicy:
        task_spec = {"name": "gap"}

        def __call__(self, obs):
            return np.zeros((*obs.shape[:2], 2))

    with pytest.warns(UserWarning, match="trained on the 'gap' task and is swept under the periodic field"):
        sweep_controllers([Controller("ppo", GapPolicy(), 5.0)], "paper")
    GapPolicy.task_spec = {"name": "periodic"}
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        sweep_controllers([Controller("ppo", GapPolicy(), 5.0)], "paper")
