"""The convoy baseline: the field push gated by the neighbours ahead and behind, sliding along walls."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from swarm_env.evaluation.episodes import evaluate, evaluation_controllers
from swarm_env.policies import ConvoyPolicy
from swarm_env.policies.cloning import warm_start_teacher


def _robot(field=(1.0, 0.0), neighbours=(), obstacle=None, control=False):
    """One robot's observation (K = 8): the field direction, neighbours as (dx, dy), an obstacle point."""
    obs = np.zeros((1, 1, 50 if control else 47), np.float32)
    obs[0, 0, 2:4] = field
    for k, (dx, dy) in enumerate(neighbours):
        obs[0, 0, 4 + 5 * k : 9 + 5 * k] = [dx, dy, 0.0, 0.0, 1.0]
    if obstacle is not None:
        obs[0, 0, 44:47] = [*obstacle, 1.0]
    return obs


#: the convoy without keeping clear of near neighbours (the rules before it, alone)
NO_CLEAR = {"clear_stop": None, "clear_free": None}
#: the convoy without its rejoin gate, its back-off and keeping clear: the other gates' values alone
GATES_ONLY = {"rejoin_start": None, "rejoin_full": None, "backoff": None, "backoff_full": None, **NO_CLEAR}


def _push(policy=None, **kwargs):
    return (policy or ConvoyPolicy())(_robot(**kwargs))[0, 0]


def _before(**kwargs):
    """``_push`` of the convoy without keeping clear (its other rules' tests)."""
    return _push(ConvoyPolicy(**NO_CLEAR), **kwargs)


def test_a_robot_alone_pushes_one_unit_along_the_field():
    np.testing.assert_allclose(_push(field=(0.6, 0.8)), [0.6, 0.8], atol=1e-7)
    np.testing.assert_allclose(ConvoyPolicy()(_robot(field=(0.6, 0.8), control=True))[0, 0], [0.6, 0.8], atol=1e-7)


@pytest.mark.parametrize(("dx", "scale"), [(0.85, 0.0), (0.9, 0.0), (0.95, 0.5), (1.0, 1.0), (1.4, 1.0)])
def test_the_push_slows_for_the_robot_ahead(dx, scale):
    np.testing.assert_allclose(_push(ConvoyPolicy(**GATES_ONLY), neighbours=[(dx, 0.0)]), [scale, 0.0], atol=1e-6)


@pytest.mark.parametrize(("dx", "push"), [(0.8, -0.5), (0.85, -0.25), (0.9, 0.0), (0.95, 0.5), (1.0, 1.0)])
def test_a_robot_pressed_against_the_one_ahead_backs_off(dx, push):
    # 0.5 action units away from it at 0.8 m (backoff_full), nothing from ahead_stop (0.9 m) on, where the gate opens
    np.testing.assert_allclose(_before(neighbours=[(dx, 0.0)]), [push, 0.0], atol=1e-6)
    np.testing.assert_allclose(
        _push(ConvoyPolicy(backoff=1.0, **NO_CLEAR), neighbours=[(dx, 0.0)]), [2 * min(push, 0) + max(push, 0), 0.0], atol=1e-6
    )
    # along the line to that robot (here along the field), and not into a wall within `wall` behind it
    f = np.array([0.6, 0.8])
    np.testing.assert_allclose(_before(field=tuple(f), neighbours=[tuple(dx * f)]), push * f, atol=1e-6)
    np.testing.assert_allclose(_before(neighbours=[(dx, 0.0)], obstacle=(-0.5, 0.0)), [max(push, 0.0), 0.0], atol=1e-6)
    assert _before(neighbours=[(0.85, 0.0), (-1.45, 0.0)])[0] == pytest.approx(-0.25)  # even while it waits for one behind


def test_the_back_off_is_from_the_nearest_robot_ahead_wherever_its_slot():
    off_axis = 0.85 * np.array([np.cos(np.pi / 6), np.sin(np.pi / 6)])  # 30 degrees off the field, in slot 2
    ahead_far = (0.88, -0.2)  # ahead too (cos > 0.5) but farther
    out = _before(neighbours=[(0.0, -1.0), ahead_far, tuple(off_axis)])
    np.testing.assert_allclose(out, -0.25 * off_axis / 0.85, atol=1e-6)
    # a raw (not unit) field: the back-off's cut to one unit leaves the robots that do not back off alone
    np.testing.assert_allclose(_before(field=(3.0, 0.0)), [3.0, 0.0], atol=1e-6)
    np.testing.assert_allclose(
        _push(ConvoyPolicy(backoff=1.0, **NO_CLEAR), neighbours=[(0.8, 0.0)], field=(3.0, 0.0)), [-1.0, 0.0], atol=1e-6
    )
    # a batch of robots: each backs off from its own robot ahead
    obs = np.concatenate(
        [_robot(neighbours=[(0.85, 0.0)]), _robot(neighbours=[(0.0, 0.9)]), _robot(neighbours=[(0.8, 0.0)])], axis=1
    )
    np.testing.assert_allclose(ConvoyPolicy(**NO_CLEAR)(obs)[0], [[-0.25, 0.0], [1.0, 0.0], [-0.5, 0.0]], atol=1e-6)


@pytest.mark.parametrize(("dx", "scale"), [(-1.0, 1.0), (-1.2, 1.0), (-1.275, 0.5), (-1.35, 0.0), (-1.45, 0.0)])
def test_the_push_waits_for_the_robot_behind(dx, scale):
    np.testing.assert_allclose(_push(ConvoyPolicy(**GATES_ONLY), neighbours=[(dx, 0.0)]), [scale, 0.0], atol=1e-6)


def test_the_nearest_robot_behind_decides_the_wait_and_side_neighbours_do_not_gate():
    np.testing.assert_allclose(_before(neighbours=[(-1.45, 0.0), (-1.0, 0.2)]), [1.0, 0.0], atol=1e-6)
    np.testing.assert_allclose(_before(neighbours=[(0.0, 0.85), (0.1, -0.85)]), [1.0, 0.0], atol=1e-6)  # beside it


@pytest.mark.parametrize(("dy", "weight"), [(1.0, 0.0), (1.15, 0.0), (1.25, 0.5), (1.35, 1.0), (1.45, 1.0)])
def test_a_robot_whose_nearest_neighbour_drifts_off_turns_back_to_the_others(dy, weight):
    out = _push(neighbours=[(0.0, dy), (0.2, dy + 0.3)])  # both beside it (no gate), the nearest at dy
    centre = np.array([0.1, dy + 0.15]) / np.linalg.norm([0.1, dy + 0.15])
    np.testing.assert_allclose(out, (1 - weight) * np.array([1.0, 0.0]) + weight * centre, atol=1e-6)
    np.testing.assert_allclose(_push(ConvoyPolicy(**GATES_ONLY), neighbours=[(0.0, dy)]), [1.0, 0.0], atol=1e-6)


def test_the_rejoin_gate_waits_with_the_others_and_keeps_off_a_near_wall():
    # the robot behind at 1.25 m: the wait gate keeps 2/3 of the push, the rejoin gate turns half of it back
    out = _push(neighbours=[(-1.25, 0.0)])
    np.testing.assert_allclose(out, 0.5 * (1 - 0.05 / 0.15) * np.array([1.0, 0.0]) + 0.5 * np.array([-1.0, 0.0]), atol=1e-6)
    # through an opening, the others back behind the wall 0.4 m away: the pull is cancelled, not pressed into it
    out = _push(field=(1.0, 0.0), neighbours=[(-1.4, 0.0)], obstacle=(-0.4, 0.0))
    np.testing.assert_allclose(out, [0.0, 0.0], atol=1e-6)
    # a robot alone sees no one to rejoin: the gated push
    np.testing.assert_allclose(_push(field=(0.0, 1.0)), [0.0, 1.0], atol=1e-7)


def test_a_wall_in_the_way_turns_the_push_along_it():
    out = _push(field=(0.8, -0.6), obstacle=(0.4, 0.0))  # a wall 0.4 m ahead, the field into it and down
    np.testing.assert_allclose(out, [0.0, -1.0], atol=1e-6)
    np.testing.assert_allclose(_push(field=(0.8, -0.6), obstacle=(1.2, 0.0)), [0.8, -0.6], atol=1e-6)  # beyond `wall`
    np.testing.assert_allclose(_push(field=(-0.8, 0.6), obstacle=(0.4, 0.0)), [-0.8, 0.6], atol=1e-6)  # field away from it


@settings(max_examples=200, deadline=None)
@given(
    angle=st.floats(0.0, 2 * np.pi),
    wall_angle=st.floats(0.0, 2 * np.pi),
    wall=st.floats(0.05, 0.99),
    neighbours=st.lists(st.tuples(st.floats(-1.5, 1.5), st.floats(-1.5, 1.5)), max_size=8),
)
def test_the_push_is_at_most_one_unit_and_the_rules_before_keeping_clear_never_point_into_a_near_wall(
    angle, wall_angle, wall, neighbours
):
    normal = np.array([np.cos(wall_angle), np.sin(wall_angle)])
    kwargs = {"field": (np.cos(angle), np.sin(angle)), "neighbours": neighbours, "obstacle": tuple(wall * normal)}
    before, out = _before(**kwargs), _push(**kwargs)
    assert np.all(np.isfinite(out))
    assert before @ normal <= 1e-6  # nothing towards the wall within `wall`: the filter would cancel it
    assert np.linalg.norm(out) <= 1.0 + 1e-6
    # keeping clear only turns a neighbour's part towards the wall if that neighbour is on the wall's far side
    near = [np.array(v) for v in neighbours if 1e-6 < np.hypot(*v) < 1.1]
    if all(v @ normal >= 0 for v in near):
        assert out @ normal <= 1e-6


@settings(max_examples=300, deadline=None)
@given(
    angle=st.floats(0.0, 2 * np.pi),
    neighbours=st.lists(st.tuples(st.floats(-1.5, 1.5), st.floats(-1.5, 1.5)), max_size=8),
    target=st.tuples(st.floats(-1.0, 1.0), st.floats(-1.0, 1.0)),
)
def test_keeping_clear_moves_the_push_no_farther_from_any_action_that_closes_on_no_near_neighbour(angle, neighbours, target):
    # each step is a relaxed projection onto a half-plane through 0 that contains z (z . n_j <= 0 for every
    # neighbour within clear_free): the push's distance to z never grows (Fejer monotone); z = 0 bounds its length
    z = np.array(target)
    near = [np.array(v) / np.hypot(*v) for v in neighbours if 1e-6 < np.hypot(*v) < 1.1]
    if any(z @ n > 0 for n in near):
        return
    kwargs = {"field": (np.cos(angle), np.sin(angle)), "neighbours": neighbours}
    before, out = _before(**kwargs), _push(**kwargs)
    assert np.linalg.norm(out - z) <= np.linalg.norm(before - z) + 1e-6
    assert np.linalg.norm(out) <= np.linalg.norm(before) + 1e-6


@settings(max_examples=200, deadline=None)
@given(angle=st.floats(0.0, 2 * np.pi), bearing=st.floats(0.0, 2 * np.pi), d=st.floats(0.05, 1.5))
def test_a_lone_neighbour_keeps_one_minus_the_square_of_one_minus_w_of_the_push_towards_it_away(angle, bearing, d):
    n = np.array([np.cos(bearing), np.sin(bearing)])
    kwargs = {"field": (np.cos(angle), np.sin(angle)), "neighbours": [tuple(d * n)]}
    before, out = _before(**kwargs), _push(**kwargs)
    w = 1 - np.clip((np.float32(d) - 0.9) / 0.2, 0, 1)  # the observation holds the distance in float32
    np.testing.assert_allclose(out, before - (1 - (1 - w) ** 2) * max(before @ n, 0.0) * n, atol=1e-5)


@pytest.mark.parametrize(("d", "left"), [(0.85, 0.0), (0.9, 0.0), (1.0, 0.25), (1.05, 0.5625), (1.1, 1.0)])
def test_the_push_keeps_clear_of_a_neighbour_beside_or_diagonally_ahead(d, left):
    # 70 degrees off the field: outside the ahead gate's 60; the push's part towards it is taken away,
    # by (d - 0.9) / 0.2 per sweep: a quarter left at 1.0 m after both sweeps
    n = np.array([np.cos(np.radians(70)), np.sin(np.radians(70))])
    out = _push(neighbours=[tuple(d * n)])
    np.testing.assert_allclose(_before(neighbours=[tuple(d * n)]), [1.0, 0.0], atol=1e-6)  # no other rule sees it
    closing = n[0]  # the unit push along x, towards it
    np.testing.assert_allclose(out, np.array([1.0, 0.0]) - (1 - left) * closing * n, atol=1e-6)
    assert out @ n >= -1e-6  # taken away, not turned back
    # pointing away from the push: nothing to take away
    np.testing.assert_allclose(_push(neighbours=[tuple(-d * n)]), _before(neighbours=[tuple(-d * n)]), atol=1e-6)


def test_keeping_clear_skips_unseen_slots_whatever_they_hold():
    obs = _robot(neighbours=[(0.95, 0.5)])
    obs[0, 0, 9:13] = np.nan  # slot 2 unseen (flag 0) with non-finite entries
    obs[0, 0, 14:16] = [0.3, 0.0]  # slot 3 unseen, close ahead
    clean = _robot(neighbours=[(0.95, 0.5)])
    np.testing.assert_allclose(ConvoyPolicy()(obs), ConvoyPolicy()(clean), atol=1e-12)
    assert np.all(np.isfinite(ConvoyPolicy()(obs)))


def test_keeping_clear_between_two_neighbours_beside_clears_the_last_and_slows_the_robot():
    # one 80 degrees to the left, one 80 degrees to the right, both at 0.85 m: each sweep takes away what closes on
    # each in turn; the last one (the right, slot 2) is left nothing towards it and the robot goes on, slower. Two
    # sweeps do not converge here: taking away the part towards the right one turned some of the push towards the
    # left one, more than the push closed on it with (the filter holds that part)
    n_left = np.array([np.cos(np.radians(80)), np.sin(np.radians(80))])
    n_right = n_left * [1.0, -1.0]
    both = [tuple(0.85 * n_left), tuple(0.85 * n_right)]
    np.testing.assert_allclose(_before(neighbours=both), [1.0, 0.0], atol=1e-6)
    out = _push(neighbours=both)
    assert abs(out @ n_right) < 1e-6
    assert n_left[0] < out @ n_left < 0.3
    assert 0.75 < np.linalg.norm(out) < 0.85


def test_bad_arguments_and_layouts_are_named():
    with pytest.raises(ValueError, match="ahead_stop"):
        ConvoyPolicy(ahead_stop=1.2, ahead_free=1.0)
    with pytest.raises(ValueError, match="wait_full"):
        ConvoyPolicy(wait_full=1.5, wait_stop=1.35)
    with pytest.raises(ValueError, match="wall"):
        ConvoyPolicy(wall=0.0)
    with pytest.raises(ValueError, match="rejoin_start < rejoin_full"):
        ConvoyPolicy(rejoin_start=1.4, rejoin_full=1.3)
    with pytest.raises(ValueError, match="or both None"):
        ConvoyPolicy(rejoin_start=None)
    with pytest.raises(ValueError, match="or both None"):  # None is off for the rejoin pair only, as a pair
        ConvoyPolicy(rejoin_full=None)
    for key, value in (("rejoin_start", "1.2"), ("ahead_stop", True), ("wall", float("nan")), ("wait_full", None)):
        with pytest.raises(TypeError, match=f"{key} must be a finite number of metres"):
            ConvoyPolicy(**{key: value})
    with pytest.raises(TypeError, match="backoff must be a finite number of action units"):
        ConvoyPolicy(backoff="0.5")
    for value in (-0.1, 1.5):
        with pytest.raises(ValueError, match=r"backoff must be in \[0, 1\] \(action units\)"):
            ConvoyPolicy(backoff=value)
    for kwargs in ({"backoff_full": 0.9}, {"backoff_full": 0.0}, {"ahead_stop": 0.8}):
        with pytest.raises(ValueError, match=r"backoff_full must be in \(0, ahead_stop\)"):
            ConvoyPolicy(**kwargs)
    ConvoyPolicy(ahead_stop=0.8, backoff=None, backoff_full=None)  # a lower ahead_stop: without the back-off, or
    ConvoyPolicy(ahead_stop=0.8, backoff_full=0.7)  # a lower backoff_full
    for kwargs in ({"backoff": None}, {"backoff_full": None}):
        with pytest.raises(ValueError, match="set together, or both None"):
            ConvoyPolicy(**kwargs)
    for kwargs in ({"clear_stop": 1.2}, {"clear_stop": 0.0}, {"clear_stop": None}, {"clear_free": None}):
        with pytest.raises(ValueError, match="clear_stop < clear_free"):
            ConvoyPolicy(**kwargs)
    with pytest.raises(TypeError, match="clear_free must be a finite number of metres"):
        ConvoyPolicy(clear_free="1.1")
    with pytest.raises(ValueError, match="observations must have"):
        ConvoyPolicy()(np.zeros((1, 1, 49), np.float32))


def test_convoy_names_in_the_evaluation_and_the_warm_start():
    alone, added = evaluation_controllers({"a": "convoy", "b": "convoy+base"})
    assert isinstance(alone.policy, ConvoyPolicy) and not alone.residual
    assert isinstance(added.policy, ConvoyPolicy) and added.residual
    assert isinstance(warm_start_teacher("convoy"), ConvoyPolicy)


def test_convoy_needs_the_filter_less_than_the_field_push_on_the_gap():
    df = evaluate({"convoy+base": "convoy+base", "field+base": "field+base"}, task="gap", gammas=(20.0,), episodes=3, seed=100)
    m = df.groupby("controller")[["interventions", "fragmented"]].mean()
    assert m.loc["convoy+base", "interventions"] < 0.6 * m.loc["field+base", "interventions"], m.to_dict()
