"""Safety of the sampled-data CBF condition for every policy in the actuator box (property-based).

The claim (swarm_env.cbf.constraints, "sampled"): from a safe state, with the filter's input held for
T_c under the exact zero-order hold, no pair comes closer than r_s, at the samples or between them,
and the decentralized QP is always feasible. Checked against five full-force adversaries, for
eta in {5, 20} (Cases 1-3) and gamma in {0.5, 1, 5, 20, 100}.
"""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from swarm_env import SwarmConfig
from swarm_env.evaluation.safety import ADVERSARIES, adversary_forces, safety_run

SAMPLE_TOL = 1e-8  # m, at the samples
# m, between samples: the derivation gives no dip in exact arithmetic; what is left is the QP's
# feasibility tolerance (1e-9 relative) mapped to positions through c_u and T_c / eta (< 1e-9 m).
BETWEEN_TOL = 1e-8


@settings(max_examples=30, deadline=None)
@given(
    case=st.sampled_from([1, 2, 3]),
    gamma=st.sampled_from([0.5, 1.0, 5.0, 20.0, 100.0]),
    adversary=st.sampled_from(ADVERSARIES),
    seed=st.integers(0, 2**31 - 1),
)
def test_sampled_condition_keeps_r_s_at_and_between_samples_without_infeasible_qps(case, gamma, adversary, seed):
    cfg = SwarmConfig.paper_case(case)
    res = safety_run(cfg, gamma, "sampled", adversary, seeds=[seed, seed + 1], steps=150)
    assert res["min_sample"] >= cfg.r_s - SAMPLE_TOL
    assert res["min_between"] >= cfg.r_s - BETWEEN_TOL
    assert res["infeasible"] == 0


@pytest.mark.parametrize("case", [1, 3])
@pytest.mark.parametrize("adversary", ADVERSARIES)
def test_the_same_adversaries_collide_without_the_filter(case, adversary):
    cfg = SwarmConfig.paper_case(case)
    res = safety_run(cfg, None, "sampled", adversary, seeds=[0, 1], steps=150)
    assert res["min_sample"] < 0.5 * cfg.r_s


def test_the_papers_condition_lets_full_force_along_the_field_through():
    """The reproduction of the bug report: eq. (12) at gamma = 5, Case 1, full force along the field."""
    cfg = SwarmConfig.paper_case(1)
    paper = safety_run(cfg, 5.0, "paper", "field", seeds=[100, 101, 102], steps=300)
    sampled = safety_run(cfg, 5.0, "sampled", "field", seeds=[100, 101, 102], steps=300)
    assert paper["min_sample"] < cfg.r_s - 1e-3
    assert sampled["min_sample"] >= cfg.r_s - SAMPLE_TOL


def test_sampled_obstacle_rows_hold_full_force_into_a_disc_and_a_wall():
    from swarm_env import Circle, Segment, SwarmCore
    from swarm_env.cbf import SafetyFilter
    from swarm_env.obstacles import nearest_obstacle_points

    obstacles = (Circle((0.0, -4.0), 1.0), Segment((-6.0, 3.5), (6.0, 3.5)))
    for eta in (5.0, 20.0):
        cfg = SwarmConfig(n_robots=6, layout="hexagonal", obstacles=obstacles, field="none", eta=eta)
        core = SwarmCore(cfg, batch_size=2)
        core.reset(np.random.default_rng(0))
        flt = SafetyFilter(cfg, gamma=20.0, condition="sampled")
        worst, infeasible = np.inf, 0
        for k in range(300):
            push = np.broadcast_to([60.0, -200.0 if k < 150 else 200.0], core.positions.shape)  # into the disc, then the wall
            u, rep = flt.filter(core.positions, core.velocities, push)
            infeasible += int((rep.status == 2).sum())
            core.step(u)
            worst = min(worst, nearest_obstacle_points(cfg.obstacles, core.positions)[1].min())
        assert worst >= flt.obstacle_distance - SAMPLE_TOL, eta
        assert infeasible == 0


def test_adversary_names_are_checked():
    from swarm_env import SwarmCore

    core = SwarmCore(SwarmConfig(n_robots=3))
    with pytest.raises(ValueError, match="adversary must be one of"):
        adversary_forces("charge", core, np.random.default_rng(0), core.positions)
    with pytest.raises(ValueError, match="adversary must be one of"):
        safety_run(SwarmConfig(n_robots=3), 5.0, "sampled", "charge")


def test_rounding_on_the_boundary_does_not_make_the_qp_infeasible():
    """A reviewer's counterexample: with c_u ~ 5e-8 (m = 10, T_c = 1 ms) a 1e-16 m rounding of the
    segment terms, divided by 2 c_u, made opposed rows infeasible and the relaxation cascaded."""
    cfg = SwarmConfig.paper_case(3, m=10.0, T_c=0.001, u_max=1000.0)
    res = safety_run(cfg, 1000.0, "sampled", "field", seeds=[0, 1, 2], steps=300)
    assert res["infeasible"] == 0
    assert res["min_sample"] >= cfg.r_s - SAMPLE_TOL
    assert res["min_between"] >= cfg.r_s - BETWEEN_TOL


def test_collinear_coasting_segment_and_wall():
    from swarm_env import Segment

    wall = Segment((0.0, 0.0), (1.0, 0.0))
    a = np.array([[2.21, 0.0], [-3.0, 0.0]])
    b = np.array([[4.0, 0.0], [-1.5, 0.0]])  # on the wall's line, not overlapping it
    near = wall.closest_to_segment(a, b)
    assert np.allclose(near, [[2.21, 0.0], [-1.5, 0.0]])


def test_sampled_condition_needs_the_box_when_the_actuator_clips():
    from swarm_env.cbf import SafetyFilter

    with pytest.raises(ValueError, match="actuator_box"):
        SafetyFilter(SwarmConfig.paper_case(1), condition="sampled", actuator_box=False)
    SafetyFilter(SwarmConfig.paper_case(1, u_max=None), condition="sampled", actuator_box=False)  # no clipping: fine


def _settled_follow_distance(case: int, gamma: float, speed: float, condition: str, steps: int) -> tuple[float, float]:
    """The pair's mean distance and the follower's mean speed over the last 200 of ``steps`` periods."""
    from swarm_env.evaluation.safety import following

    out = following(case, [gamma], [speed], condition, steps=steps, mean_over=200)
    return float(out["distance"][0]), float(out["follower_speed"][0])


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"gammas": [1.0], "speeds": [0.1, 0.2]}, "equal length"),
        ({"gammas": [], "speeds": []}, "equal length"),
        ({"gammas": [0.0], "speeds": [0.1]}, "gammas must be"),
        ({"gammas": [1.0], "speeds": [0.0]}, "speeds must be in"),
        ({"gammas": [1.0], "speeds": [10.0]}, "speeds must be in"),  # u_max / eta = 10 m/s: the box cannot hold it
        ({"gammas": [1.0], "speeds": [0.1], "steps": 0}, "steps must be"),
        ({"gammas": [1.0], "speeds": [0.1], "steps": 10, "mean_over": 11}, "mean_over must be <="),
        ({"gammas": [1.0], "speeds": [0.1], "condition": "exact"}, "condition"),
    ],
)
def test_following_names_bad_arguments(kwargs, match):
    from swarm_env.evaluation.safety import following

    with pytest.raises(ValueError, match=match):
        following(1, **kwargs)


def test_following_batches_pairs_independently():
    from swarm_env.evaluation.safety import following

    both = following(1, [0.5, 2.0], [0.2, 0.4], steps=300, mean_over=50)
    one = following(1, [2.0], [0.4], steps=300, mean_over=50)
    assert both["distance"].shape == (2,)
    assert both["distance"][1] == pytest.approx(one["distance"][0], rel=1e-12)
    assert both["follower_speed"][1] == pytest.approx(one["follower_speed"][0], rel=1e-12)


@settings(max_examples=12, deadline=None)
@given(case=st.sampled_from([1, 3]), gamma=st.floats(0.5, 5.0), speed=st.floats(0.05, 1.0))
def test_sampled_condition_lets_a_follower_keep_up_only_from_r_s_plus_2v_over_gamma(case, gamma, speed):
    # each robot's coasting point may advance towards the other's by half the pair's allowed decay, gamma T_c h / 2
    # per period when both move alike, whatever the other does next: following at v takes h = d - r_s = 2 v / gamma,
    # whatever eta (Case 3: 5, Case 1: 20) (docs/safety.md, "The price: following"); it settles at about gamma / 4 per second
    cfg = SwarmConfig.paper_case(case)
    d, v = _settled_follow_distance(case, gamma, speed, "sampled", steps=int(2400 / gamma) + 1)
    margin = 2.0 * speed / gamma
    assert abs(v - speed) <= 0.01 * speed
    assert abs((d - cfg.r_s) - margin) <= 0.02 * margin  # a whole budget per robot would be off by half the margin


@pytest.mark.parametrize(("case", "gamma", "speed"), [(1, 0.5, 0.2), (1, 1.0, 0.4), (1, 2.0, 0.8), (3, 1.0, 0.8)])
def test_papers_condition_lets_a_follower_keep_up_from_r_s_plus_2_t_c_eta_v_over_m_gamma(case, gamma, speed):
    cfg = SwarmConfig.paper_case(case)
    d, v = _settled_follow_distance(case, gamma, speed, "paper", steps=int(2400 / gamma) + 1)
    margin = 2 * cfg.T_c * cfg.eta * speed / (cfg.m * gamma)  # 0.8 v / gamma with eta = 20, 0.2 v / gamma with 5
    assert abs(v - speed) <= 0.01 * speed
    assert abs((d - cfg.r_s) - margin) <= 0.02 * margin


def test_papers_condition_has_no_row_beyond_r_v():
    # the law asks for 0.8 + 0.8 x 0.8 / 0.5 = 2.08 m, beyond r_v = 1.5 m: the follower is not held there and rides
    # the edge of sight instead (its row switches on inside r_v)
    cfg = SwarmConfig.paper_case(1)
    d, v = _settled_follow_distance(1, 0.5, 0.8, "paper", steps=3000)
    assert abs(d - cfg.r_v) <= 0.02
    assert abs(v - 0.8) <= 0.05
