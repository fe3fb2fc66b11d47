"""The situation entries (position, clock) and the docking controller that reads them."""

from __future__ import annotations

import numpy as np
import pytest

from swarm_env import SwarmConfig
from swarm_env.pipeline import SwarmPipeline
from swarm_env.policies import ConvoyPolicy, DockPolicy
from swarm_env.policies.base import _neighbour_width
from swarm_env.tasks import GapTask


def _pipe(batch: int = 2, gamma: float | None = 1.0, **task) -> SwarmPipeline:
    return SwarmPipeline(SwarmConfig.paper_case(1), GapTask(**task), batch_size=batch, gamma=gamma, max_episode_steps=50)


def test_situation_entries_follow_the_control_entries_and_hold_position_and_clock():
    pipe = _pipe(observe_situation=True)
    obs, _ = pipe.reset(seed=0)
    labels = pipe.observation_labels()
    assert obs.shape == (2, 20, 53)
    assert len(labels) == 53
    assert labels[47:] == ["cbf_log10_gamma", "cbf_on", "cbf_paper_condition", "situation_x", "situation_y", "situation_time"]
    np.testing.assert_allclose(obs[..., 50:52], pipe.core.positions, rtol=1e-6)  # the opening's centre is (0, 0)
    assert (obs[..., 52] == 0).all()
    for _ in range(3):
        obs, *_ = pipe.step(np.zeros((2, 20, 2)))
    np.testing.assert_allclose(obs[..., 52], 3 * pipe.config.T_c, rtol=1e-6)
    low, high = pipe.observation_bounds()
    assert low.shape == high.shape == (53,)
    assert low[52] == 0
    assert np.isinf(high[50:]).all()
    assert np.isinf(low[50:52]).all()


def test_situation_entries_are_relative_to_the_opening_and_off_by_default():
    shifted = _pipe(observe_situation=True, wall_x=2.0, start_x=-1.0)
    obs, _ = shifted.reset(seed=0)
    np.testing.assert_allclose(obs[..., 50], shifted.core.positions[..., 0] - 2.0, rtol=1e-5, atol=1e-6)
    assert _pipe().reset(seed=0)[0].shape[-1] == 50
    assert _pipe(observe_control=False, observe_situation=True).reset(seed=0)[0].shape[-1] == 50
    with pytest.raises(TypeError, match="observe_situation"):
        GapTask(observe_situation=1)


@pytest.mark.parametrize(("width", "k"), [(47, 8), (50, 8), (53, 8), (42, 7), (48, 7)])
def test_neighbour_width_is_unique_with_either_block(width, k):
    assert _neighbour_width(width) == k


def test_the_convoy_acts_the_same_whatever_blocks_follow():
    pipe = _pipe(observe_situation=True)
    obs, _ = pipe.reset(seed=3)
    convoy = ConvoyPolicy()
    np.testing.assert_array_equal(convoy(obs), convoy(obs[..., :47]))


def test_dock_needs_the_situation_and_control_entries():
    with pytest.raises(ValueError, match="observe_situation"):
        DockPolicy()(np.zeros((1, 2, 50), np.float32))
    with pytest.raises(ValueError, match="observe_situation"):
        DockPolicy().row_slots(np.zeros((1, 2, 50), np.float32))
    for bad in ((2.0, 1.0), (0.4,), (0.4, 1.0, 2.0), 0.4, "04"):
        with pytest.raises(ValueError, match=r"gammas must be a range \(low, high\)"):
            DockPolicy(gammas=bad)
    with pytest.raises(ValueError, match="corridor < docked_x"):
        DockPolicy(corridor=2.5, docked_x=2.4)
    for bad in (0, -7.0, float("nan"), float("inf"), True, "7"):
        with pytest.raises(ValueError, match="slot_rate must be a finite number > 0"):
            DockPolicy(slot_rate=bad)


def _gamma_obs(gammas: list[float]) -> np.ndarray:
    """One robot per gamma, behind the filter, its gamma observed as the task writes it (log10, float32)."""
    obs = np.zeros((1, len(gammas), 53), np.float32)
    obs[..., 47] = np.log10(np.asarray(gammas, np.float32))
    obs[..., 48] = 1.0
    return obs


def test_the_row_has_fewer_slots_where_gamma_is_low():
    gammas = [0.4, 0.5, 0.55, 0.6, 0.7, 0.8, 0.95, 1.0, 2.0, 20.0]
    assert DockPolicy().row_slots(_gamma_obs(gammas))[0].tolist() == [2, 3, 3, 4, 4, 5, 6, 7, 7, 7]
    assert DockPolicy(slot_rate=None).row_slots(_gamma_obs(gammas))[0].tolist() == [7] * len(gammas)
    assert DockPolicy(slot_rate=1.0, slots=3).row_slots(_gamma_obs([0.5, 2.5, 9.0]))[0].tolist() == [1, 2, 3]


def test_a_robot_at_a_low_gamma_docks_in_the_farthest_slot_of_its_shorter_row():
    obs = _gamma_obs([0.5, 1.0])
    obs[..., 50:52] = [2.17, 1.0]  # in the corridor behind the wall, seeing no robot docked: the farthest slot
    ty = np.array([0.7 + 1.4 * 2, 0.7 + 1.4 * 6])  # slot 3 at gamma 0.5, slot 7 at gamma 1
    np.testing.assert_allclose(DockPolicy(gain=0.1)(obs)[0, :, 1], 0.1 * (ty - 1.0), atol=1e-6)
    fixed = DockPolicy(gain=0.1, slot_rate=None, gammas=(0.4, 3.5))(obs)[0, :, 1]
    np.testing.assert_allclose(fixed, 0.1 * (ty[1] - 1.0), atol=1e-6)  # a fixed row: slot 7 at both


def test_dock_is_the_convoy_outside_its_gamma_range_and_without_the_filter():
    dock, convoy = DockPolicy(), ConvoyPolicy()
    for gamma in (0.3, 5.0, None):
        pipe = _pipe(gamma=gamma, observe_situation=True)
        obs, _ = pipe.reset(seed=1)
        np.testing.assert_array_equal(dock(obs), convoy(obs))
    pipe = _pipe(gamma=1.0, observe_situation=True)
    obs, _ = pipe.reset(seed=1)
    assert not np.allclose(dock(obs), convoy(obs))  # at gamma 1 it docks: its lanes, not the field


def test_dock_passes_connected_at_gamma_half_with_a_row_that_fills_where_a_full_row_tears():
    from swarm_env.evaluation.episodes import evaluate

    controllers = {"dock": DockPolicy(), "full row": DockPolicy(slot_rate=None, gammas=(0.4, 3.5)), "convoy": "convoy"}
    df = evaluate(controllers, task="gap", gammas=[0.5], episodes=6, seed=300)  # the protocol's are seed 100's
    success = df.groupby("controller")["success"].mean()
    torn = df.groupby("controller")["fragmented"].sum()
    assert df["collisions"].sum() == 0
    assert torn["dock"] == 0
    assert success["dock"] >= 0.35  # 20 protocol episodes: 0.40 (3 slots a side and the 2 bridge robots)
    assert torn["full row"] >= 5  # 7 slots a side do not fill within the episode at gamma 0.5 (measured: 6 of 6)
    assert success["dock"] >= success["convoy"] + 0.15


def test_dock_passes_the_gap_connected_at_gamma_1_where_the_convoy_passes_less():
    from swarm_env.evaluation.episodes import evaluate

    df = evaluate({"dock": "dock", "convoy": "convoy"}, task="gap", gammas=[1.0], episodes=6, seed=100)
    success = df.groupby("controller")["success"].mean()
    assert df["collisions"].sum() == 0
    assert success["dock"] >= 0.7  # 20 protocol episodes: 0.80 (docs/rl.md)
    assert success["dock"] >= success["convoy"] + 0.25


def _queue_obs(neighbour: tuple[float, float] | None, y: float = 1.2, mask: float = 1.0) -> np.ndarray:
    """One robot 2 m before the wall at ``y`` (its lane is y = 0.6 on its side), gamma 1 behind the filter, and
    one neighbour slot at the offset ``neighbour`` (or none), its mask ``mask``."""
    obs = np.zeros((1, 1, 53), np.float32)
    obs[..., 48] = 1.0  # filtered, log10 gamma 0
    obs[..., 50:52] = [-2.0, y]
    if neighbour is not None:
        obs[..., 4:6], obs[..., 8] = neighbour, mask
    return obs


def test_dock_waits_in_the_queue_while_a_robot_nearer_its_lane_is_alongside():
    dock, pushing = DockPolicy(), DockPolicy(give_way=None)
    assert dock(_queue_obs(None))[0, 0, 0] == 1.0  # alone: full push along +x
    assert dock(_queue_obs((0.3, -0.6)))[0, 0, 0] == 0.0  # a robot in its lane, alongside: it waits
    assert pushing(_queue_obs((0.3, -0.6)))[0, 0, 0] == 1.0
    assert dock(_queue_obs((-0.9, -0.6)))[0, 0, 0] == 1.0  # that robot behind it: it goes first
    assert dock(_queue_obs((1.1, -0.6)))[0, 0, 0] == 1.0  # far enough ahead: it follows
    assert dock(_queue_obs((0.3, -0.2)))[0, 0, 0] == 1.0  # nearer the lane by less than give_way
    assert dock(_queue_obs((0.3, -0.6), mask=0.0))[0, 0, 0] == 1.0  # an empty neighbour slot
    assert dock(_queue_obs((0.3, -2.0), y=1.9))[0, 0, 0] == 1.0  # at y = -0.1, nearer the other lane: not its
    assert dock(_queue_obs((0.3, -1.2), y=1.9))[0, 0, 0] == 0.0  # at y = 0.7, nearer its own lane: it waits
    np.testing.assert_array_equal(dock(_queue_obs((0.3, -0.6)))[..., 1], pushing(_queue_obs((0.3, -0.6)))[..., 1])
    for bad in (-0.1, float("inf"), float("nan"), True, "0.5"):
        with pytest.raises(ValueError, match="give_way"):
            DockPolicy(give_way=bad)
    for bad in ((1.0, -0.5), (0.0,), None, (False, True), (0.0, float("inf")), 1.0):
        with pytest.raises(ValueError, match="alongside"):
            DockPolicy(alongside=bad)
    assert DockPolicy(give_way=np.float32(0.5), alongside=[np.int64(-1), 1]).params()["alongside"] == [-1.0, 1.0]


def test_giving_way_keeps_dock_connected_at_gamma_1_beside_the_protocols_start_states():
    from swarm_env.evaluation.episodes import evaluate

    controllers = {"give way": DockPolicy(), "push": DockPolicy(give_way=None)}
    df = evaluate(controllers, task="gap", gammas=[1.0], episodes=20, seed=300)  # the protocol's are seed 100's
    torn = df.groupby("controller")["fragmented"].sum()
    assert df["collisions"].sum() == 0
    assert torn["give way"] == 0  # measured: 0 of 20, success 0.80
    assert torn["push"] >= 3  # measured: 4 of 20 (three abreast at the opening, where the filter holds all three)
    assert df[df.controller == "give way"]["success"].mean() >= 0.78


def test_a_dock_recorded_before_it_gave_way_loads_without_it():
    from swarm_env.policies.teachers import teacher_policy

    record = DockPolicy().params()
    assert DockPolicy(**record).params() == record
    del record["give_way"], record["alongside"]
    assert teacher_policy("dock", record).give_way is None
    assert teacher_policy("dock", record).slot_rate == 7.0
    del record["slot_rate"]  # a record from before the row's slots followed gamma: a fixed row
    assert teacher_policy("dock", record).slot_rate is None
    assert teacher_policy("dock").slot_rate == 7.0
    assert teacher_policy("dock").give_way == 0.5
    assert DockPolicy().give_way == 0.5
    assert teacher_policy("dock", {}).give_way is None  # a record without params: a run from before
    assert (teacher_policy("dock", {}).slot_rate, teacher_policy("dock", {}).gammas) == (None, (0.85, 3.5))


def test_the_documented_runs_keep_the_dock_they_were_trained_to_correct():
    from pathlib import Path

    from swarm_env.policies import RunPolicy

    rl = Path(__file__).parents[1] / "docs" / "results" / "rl"
    push, std1 = RunPolicy(rl / "gap-ppo-push" / "seed0"), RunPolicy(rl / "gap-ppo-std1" / "seed0")
    assert (push.residual_to, std1.residual_to) == ("dock", "dock")
    assert push._plus.teacher.give_way is None  # trained before dock gave way in the queue
    assert std1._plus.teacher.give_way == 0.5
    row7, default = RunPolicy(rl / "gap-ppo-row7" / "seed0"), RunPolicy(rl / "gap-ppo" / "seed0")
    assert (row7._plus.teacher.slot_rate, row7._plus.teacher.gammas) == (None, (0.85, 3.5))  # before the row followed gamma
    assert (std1._plus.teacher.slot_rate, push._plus.teacher.slot_rate) == (None, None)
    assert default._plus.teacher.params() == DockPolicy().params()


def test_dock_acts_the_same_on_an_sb3_vecenvs_flat_slots():
    pipe = _pipe(batch=3, observe_situation=True)
    obs, _ = pipe.reset(seed=2)
    dock = DockPolicy()
    flat = dock(obs.reshape(-1, obs.shape[-1]))
    np.testing.assert_array_equal(flat.reshape(obs.shape[0], obs.shape[1], 2), dock(obs))
    rows = _gamma_obs([0.5, 0.7, 1.0, 0.5]).reshape(2, 2, 53)  # behind the wall at gammas whose rows differ
    rows[..., 50:52] = [[2.17, 1.0], [2.17, -2.0]]
    np.testing.assert_array_equal(dock(rows.reshape(4, 53)).reshape(2, 2, 2), dock(rows))
    assert dock.row_slots(rows.reshape(4, 53)).tolist() == [3, 4, 7, 3]


def test_training_takes_dock_only_with_the_situation_entries():
    from swarm_env.policies.teachers import teacher_policy
    from swarm_env.training import TrainConfig

    assert isinstance(teacher_policy("dock"), DockPolicy)
    recorded = DockPolicy(lane=0.5).params()  # what config.json keeps: the same controller comes back
    assert teacher_policy("dock", recorded).params() == recorded
    with pytest.raises(TypeError):
        teacher_policy("dock", {"bogus": 1.0})
    with pytest.raises(ValueError, match="built for the gap task"):
        TrainConfig(task="periodic", residual_to="dock", observe_situation=True).validate()
    with pytest.raises(ValueError, match=r"set observe_situation, or correct the convoy on the local observation"):
        TrainConfig(task="gap", residual_to="dock", observe_situation=False).validate()
    with pytest.raises(ValueError, match="observe_situation"):
        TrainConfig(task="gap", residual_to=None, warm_start="dock", observe_situation=False).validate()
    with pytest.raises(ValueError, match="observe_situation must be True or False"):
        TrainConfig(task="gap", observe_situation="yes").validate()
    TrainConfig(task="gap", residual_to="dock", observe_situation=True).validate()  # accepted


def test_train_cli_passes_the_situation_flag():
    import argparse

    from swarm_env.cli.train import add_train

    parser = argparse.ArgumentParser()
    add_train(parser.add_subparsers())
    args = parser.parse_args(["train", "--residual-to", "dock", "--observe-situation"])
    assert args.residual_to == "dock"
    assert args.observe_situation is True
    assert parser.parse_args(["train"]).observe_situation is None  # TrainConfig's default: on with dock
    assert parser.parse_args(["train", "--no-observe-situation"]).observe_situation is False


def test_the_training_defaults_follow_the_controller_corrected():
    import dataclasses

    from swarm_env.training import RECIPES, TrainConfig

    assert not TrainConfig().is_resolved()
    assert TrainConfig().correction_scale is None  # left to the controller
    gap = TrainConfig().resolved()  # the gap task corrects dock, with its defaults
    assert gap.is_resolved()
    assert gap.resolved() == gap
    assert (gap.residual_to, gap.observe_situation, gap.correction_scale, gap.penalty_beyond_teacher) == ("dock", True, 0.1, True)
    assert (gap.intervention_penalty, gap.discount, gap.warm_start, gap.log_std_init) == (100.0, 0.999, "dock", -1.5)
    assert gap.reward == {"torn": 0.0, "fragmentation": 0.0, "isolation": 0.0, "cohesion": 0.0}
    gap.validate()
    convoy_like = (TrainConfig(task="periodic"), TrainConfig(task="source"), TrainConfig(residual_to="convoy"),
                   TrainConfig(residual_to=None), TrainConfig(residual_to="field"),
                   TrainConfig(gamma=5.0), TrainConfig(gamma="4:20"), TrainConfig(case=2),  # dock does not dock there
                   dataclasses.replace(TrainConfig(), residual_to="convoy"),  # the defaults follow a replaced controller
                   dataclasses.replace(TrainConfig(), task="periodic"))  # fmt: skip
    for cfg in map(TrainConfig.resolved, convoy_like):
        assert (cfg.observe_situation, cfg.correction_scale, cfg.penalty_beyond_teacher) == (False, 0.3, False)
        assert (cfg.intervention_penalty, cfg.discount, cfg.reward, cfg.log_std_init) == (50.0, 0.99, {"torn": 10_000.0}, -1.0)
        assert cfg.residual_to in ("convoy", "field", None)
        cfg.validate()
    assert TrainConfig(gamma="0.5:2").resolved().residual_to == "dock"  # reaches dock's range
    assert dataclasses.replace(TrainConfig(task="periodic"), task="gap").resolved().residual_to == "dock"
    mixed = TrainConfig(correction_scale=0.2, discount=0.95, reward=None, log_std_init=-1.0).resolved()  # what is set stays set
    assert (mixed.residual_to, mixed.correction_scale, mixed.discount, mixed.reward) == ("dock", 0.2, 0.95, None)
    assert mixed.log_std_init == -1.0
    for unfiltered in (TrainConfig(gamma=None), TrainConfig(gamma=None, intervention_penalty=50.0)):
        r = unfiltered.resolved()  # nothing intervenes: no penalty (as recorded), none beyond the controller
        assert (r.intervention_penalty, r.penalty_beyond_teacher) == (0.0, False)
        unfiltered.validate()
    free = TrainConfig(intervention_penalty=0.0)  # no penalty: nothing to penalize beyond dock's own either
    assert free.resolved().penalty_beyond_teacher is False
    free.validate()
    with pytest.raises(ValueError, match="penalty_beyond_teacher needs a residual_to controller and an intervention_penalty > 0"):
        TrainConfig(intervention_penalty=0.0, penalty_beyond_teacher=True).validate()
    scratch = TrainConfig(residual_to=None, warm_start="dock").resolved()  # starts as dock, corrects nothing
    assert (scratch.observe_situation, scratch.correction_scale, scratch.penalty_beyond_teacher) == (True, 0.3, False)
    assert scratch.log_std_init == -1.0  # its noise is in whole actions, not a correction's
    assert TrainConfig(algo="sac").resolved().log_std_init == -3.0  # SB3's SAC's own, as applied
    assert TrainConfig(algo="sac", log_std_init=-1.0).resolved().log_std_init == -1.0
    assert scratch.reward == RECIPES["dock"]["reward"]
    scratch.validate()
    gap.reward["torn"] = 5.0  # each config's weights are its own
    assert RECIPES["dock"]["reward"]["torn"] == 0.0
    assert TrainConfig().resolved().reward["torn"] == 0.0


def test_the_train_cli_merges_reward_weights_over_the_controllers_and_records_what_it_applies(tmp_path, monkeypatch):
    from swarm_env import cli, training

    seen = []
    monkeypatch.setattr(training, "train", lambda cfg: seen.append(cfg.resolved()) or (_ for _ in ()).throw(KeyboardInterrupt))
    for argv, reward in (
        ([], RECIPES_DOCK),
        (["--reward", "torn=5"], {**RECIPES_DOCK, "torn": 5.0}),
        (["--residual-to", "convoy", "--reward", "cohesion=0"], {"torn": 10_000.0, "cohesion": 0.0}),
        (["--task", "periodic", "--reward", "torn=1"], {"torn": 1.0}),
    ):
        assert cli.main(["train", *argv, "--out", str(tmp_path / "never")]) == 130  # stopped before any training
        assert seen[-1].reward == reward
    assert cli.main(["train", "--gamma", "none", "--intervention-penalty", "50", "--out", str(tmp_path / "n")]) == 130
    assert (seen[-1].intervention_penalty, seen[-1].penalty_beyond_teacher) == (0.0, False)  # as it is applied
    assert cli.main(["train", "--intervention-penalty", "0", "--out", str(tmp_path / "z")]) == 130  # the pen0 ablation
    assert (seen[-1].residual_to, seen[-1].penalty_beyond_teacher) == ("dock", False)
    assert seen[-1].log_std_init == -1.5  # dock's exploration
    assert cli.main(["train", "--log-std-init", "-1", "--out", str(tmp_path / "s")]) == 130
    assert seen[-1].log_std_init == -1.0
    assert cli.main(["train", "--residual-to", "convoy", "--out", str(tmp_path / "c")]) == 130
    assert seen[-1].log_std_init == -1.0


RECIPES_DOCK = {"torn": 0.0, "fragmentation": 0.0, "isolation": 0.0, "cohesion": 0.0}


def test_the_front_ends_pass_their_checkers_with_the_situation_entries():
    import gymnasium
    from gymnasium.utils.env_checker import check_env
    from pettingzoo.test import parallel_api_test

    from swarm_env.parallel import parallel_env

    env = parallel_env(task=GapTask(observe_situation=True), max_episode_steps=30, n_robots=6)
    parallel_api_test(env, num_cycles=20)
    assert env.observation_space(env.possible_agents[0]).shape == (53,)
    gym_env = gymnasium.make("SwarmCBF-v0", task=GapTask(observe_situation=True), max_episode_steps=20, n_robots=6)
    check_env(gym_env.unwrapped, skip_render_check=True)
    assert gym_env.observation_space.shape == (6 * 53,)


def test_train_cli_takes_reward_weights_and_the_discount():
    import argparse

    from swarm_env.cli.train import add_train

    parser = argparse.ArgumentParser()
    add_train(parser.add_subparsers())
    args = parser.parse_args(["train", "--reward", "torn=0", "fragmentation=0.5", "--discount", "0.999"])
    assert dict(args.reward) == {"torn": 0.0, "fragmentation": 0.5}
    assert args.discount == 0.999
    assert parser.parse_args(["train"]).reward is None
    for bad in ("torn", "torn=x", "=1", "torn=nan"):
        with pytest.raises(SystemExit):
            parser.parse_args(["train", "--reward", bad])


@pytest.mark.parametrize("width", [46, 49, 51])
def test_neighbour_width_refuses_a_width_no_layout_has(width):
    with pytest.raises(ValueError, match="observations must have"):
        _neighbour_width(width)


def test_run_columns_pick_a_runs_own_blocks():
    from swarm_env.policies.sb3 import run_columns

    assert run_columns(50, 50, True, False) is None
    np.testing.assert_array_equal(run_columns(53, 50, True, False), np.arange(50))
    np.testing.assert_array_equal(run_columns(53, 50, False, True), np.r_[np.arange(47), np.arange(50, 53)])
    np.testing.assert_array_equal(run_columns(53, 47, False, False), np.arange(47))
    np.testing.assert_array_equal(run_columns(50, 47, False, False), np.arange(47))
    with pytest.raises(ValueError, match="cannot read"):
        run_columns(52, 50, True, False)


def test_a_stored_run_acts_the_same_whatever_blocks_follow_its_layout():
    pytest.importorskip("stable_baselines3")  # the rl extra
    from pathlib import Path

    from swarm_env.policies import RunPolicy

    run = RunPolicy(Path(__file__).parent / "data" / "gap-ppo-v0")  # trained on 47 entries
    obs, _ = _pipe(gamma=1.0, observe_situation=True).reset(seed=4)
    reference = run(obs[..., :47])
    np.testing.assert_array_equal(run(obs), reference)
    np.testing.assert_array_equal(run(obs[..., :50]), reference)


def test_evaluate_refuses_dock_on_another_task():
    from swarm_env.evaluation.episodes import evaluate

    with pytest.raises(ValueError, match="built for the 'gap' task"):
        evaluate({"dock": "dock"}, task="periodic", gammas=[1.0], episodes=1, max_episode_steps=5)


def test_the_sweep_gives_dock_its_situation_entries():
    from swarm_env.evaluation.sweep.simulation import _pipeline
    from swarm_env.policies import Controller

    controllers = [Controller("dock", DockPolicy(), gamma=1.0)]
    pipe = _pipeline(SwarmConfig.paper_case(1), controllers, np.array([10.0]), "exact", None, None, "sampled")
    assert pipe.task.observe_situation
    assert pipe.task.observe_control


def test_a_centralized_model_reads_its_robots_first_entries_beside_dock(tmp_path):
    pytest.importorskip("stable_baselines3")  # the rl extra
    import gymnasium
    from stable_baselines3 import PPO

    from swarm_env.policies import SB3Policy

    central = gymnasium.make("SwarmCBF-v0", gamma=None, n_robots=4)  # the default task: 47 entries per robot
    PPO("MlpPolicy", central, seed=0, device="cpu").save(tmp_path / "central")
    policy = SB3Policy(str(tmp_path / "central.zip"))
    obs = np.random.default_rng(0).normal(size=(2, 4, 53)).astype(np.float32)  # with both blocks appended
    np.testing.assert_array_equal(policy(obs), policy(obs[..., :47]))
    with pytest.raises(ValueError, match="trained on another configuration"):
        policy(obs[..., :52])
