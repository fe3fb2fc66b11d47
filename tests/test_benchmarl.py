"""The BenchMARL task: MAPPO, IPPO and MASAC train on the swarm tasks behind the filter (tiny budgets)."""

import importlib.util
import sys
from pathlib import Path

import pytest

pytest.importorskip("benchmarl")  # the third-party package (the torchrl extra); our module is imported below

from swarm_env.benchmarl import SwarmTask, SwarmTaskClass, evaluate_policy, make_experiment
from swarm_env.torchrl import SwarmEnv

TINY = {"max_steps": 40, "gamma": 5.0, "overrides": {"n_robots": 6, "layout": "hexagonal"}}


def test_task_enum_and_config():
    task = SwarmTask.GAP.get_task(config={"max_steps": 50})
    assert isinstance(task, SwarmTaskClass) and task.config["gamma"] == 5.0 and task.config["condition"] == "sampled"
    assert SwarmTask.PERIODIC.get_from_yaml().config["max_steps"] == 400
    env = task.get_env_fun(num_envs=2, continuous_actions=True, seed=0, device="cpu")()
    assert isinstance(env, SwarmEnv) and env.batch_size == (2,) and task.max_steps(env) == 50
    assert list(task.observation_spec(env)["agents"].keys()) == ["observation"]
    assert task.action_spec(env)["agents", "action"].shape == (20, 2)
    assert task.group_map(env) == {"agents": [f"robot_{i}" for i in range(20)]}
    with pytest.raises(TypeError, match="unknown entries"):
        SwarmTask.GAP.get_task(config={"max_step": 5})
    with pytest.raises(ValueError, match="continuous"):
        task.get_env_fun(num_envs=2, continuous_actions=False, seed=0, device="cpu")
    with pytest.raises(ValueError, match="algorithm"):
        make_experiment("gap", "qmix")


@pytest.mark.parametrize("algorithm", ["mappo", "ippo", "masac"])
def test_algorithm_trains_behind_the_filter(algorithm, tmp_path):
    exp = make_experiment(
        "gap",
        algorithm,
        frames=160,
        frames_per_batch=80,
        n_swarms=2,
        save_folder=str(tmp_path),
        evaluation_episodes=1,
        train_iters=2,
        task_config=TINY,
    )
    exp.run()
    assert exp.n_iters_performed == 2 and exp.total_frames == 160
    res = evaluate_policy(exp, n_swarms=2)
    assert res["collisions"] == 0 and res["cost"] == 0
    assert 0.0 <= res["success"] <= 1.0
    assert list(tmp_path.rglob("*.csv"))  # BenchMARL's csv logger wrote its scalars


def test_example_runs(tmp_path):
    path = Path(__file__).resolve().parent.parent / "examples" / "benchmarl_mappo.py"
    spec = importlib.util.spec_from_file_location("benchmarl_mappo", path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules["benchmarl_mappo"] = mod
    spec.loader.exec_module(mod)
    res = mod.main(
        [
            "--frames",
            "200",
            "--frames-per-batch",
            "100",
            "--swarms",
            "2",
            "--episode-steps",
            "50",
            "--train-iters",
            "1",
            "--eval-swarms",
            "2",
            "--out",
            str(tmp_path),
        ]
    )
    assert res["frames"] == 200 and res["collisions"] == 0
