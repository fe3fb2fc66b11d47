import numpy as np
import pytest
from numpy.testing import assert_allclose

from swarm_env import Circle, NoField, PeriodicField, Segment, SourceField, box_walls
from swarm_env.obstacles import nearest_obstacle_points


def _fd_gradient(field, pos, t, h=1e-6):
    g = np.zeros_like(pos)
    for k in range(2):
        e = np.zeros(2)
        e[k] = h
        g[..., k] = (field.value(pos + e, t) - field.value(pos - e, t)) / (2 * h)
    return g


@pytest.mark.parametrize(
    "field", [PeriodicField(0.01, 32.0, 8.0), PeriodicField(0.3, 5.0, 2.0, axis=1), SourceField((3.0, -2.0))]
)
def test_gradient_matches_finite_differences(field, rng):
    pos = rng.uniform(-10, 10, size=(3, 7, 2))
    t = rng.uniform(0, 10, size=3)
    assert_allclose(field.gradient(pos, t), _fd_gradient(field, pos, t), atol=1e-7)


def test_periodic_field_literal_reading_is_square_wave():
    f = PeriodicField(0.01, 32.0, 8.0)
    pos = np.array([[[-3.0, 0.0], [2.0, 1.0], [0.0, 5.0]]])
    d = f.direction(pos, np.array([2.0]))  # sin(2 pi t / T_f) = 1
    # unit vectors along x, pointing towards x = 0 (squeeze), and exactly 0 where the gradient vanishes
    assert_allclose(d, [[[1.0, 0.0], [-1.0, 0.0], [0.0, 0.0]]])
    d = f.direction(pos, np.array([6.0]))  # sin = -1: stretch
    assert_allclose(d, [[[-1.0, 0.0], [1.0, 0.0], [0.0, 0.0]]])
    d0 = f.direction(pos, np.array([0.0]))  # t = 0: no gradient, no NaN
    assert np.all(d0 == 0.0)


def test_periodic_field_per_swarm_periods():
    f = PeriodicField(0.01, 32.0, period=np.array([1.0, 4.0]))
    pos = np.array([[[2.0, 0.0]], [[2.0, 0.0]]])
    g = f.gradient(pos, np.array([0.25, 0.25]))
    single = PeriodicField(0.01, 32.0, 4.0).gradient(pos[1:], np.array([0.25]))
    assert_allclose(g[1:], single)
    assert abs(g[0, 0, 0]) > abs(g[1, 0, 0])


def test_source_field_points_to_source_and_vanishes_on_it():
    f = SourceField((1.0, 1.0))
    pos = np.array([[[4.0, 5.0], [1.0, 1.0]]])
    d = f.direction(pos, np.zeros(1))
    assert_allclose(d[0, 0], [-0.6, -0.8])
    assert np.all(d[0, 1] == 0)


def test_no_field_and_bad_parameters():
    pos = np.ones((2, 3, 2))
    assert np.all(NoField().direction(pos, np.zeros(2)) == 0)
    with pytest.raises(ValueError, match="period must be > 0"):
        PeriodicField(period=0.0)
    with pytest.raises(ValueError, match="axis"):
        PeriodicField(axis=2)
    with pytest.raises(ValueError, match="source"):
        SourceField((1.0, 2.0, 3.0))


def test_obstacle_nearest_points_brute_force(rng):
    obstacles = [Circle((0.0, 0.0), 1.0), Segment((2.0, -3.0), (2.0, 3.0)), *box_walls(-5, 5, -5, 5)]
    pos = rng.uniform(-4.5, 4.5, size=(2, 50, 2))
    points, dist = nearest_obstacle_points(obstacles, pos)
    # brute force: sample every obstacle's boundary densely
    samples = []
    th = np.linspace(0, 2 * np.pi, 20001)
    samples.append(np.stack([np.cos(th), np.sin(th)], 1))
    s = np.linspace(0, 1, 20001)[:, None]
    for seg in obstacles[1:]:
        samples.append(seg.start + s * (seg.end - seg.start))
    samples = np.concatenate(samples)
    brute = np.sqrt(((pos[..., None, :] - samples) ** 2).sum(-1)).min(-1)
    assert_allclose(np.abs(dist), brute, atol=2e-3)  # signed: negative inside the disc
    assert_allclose(np.sqrt(((points - pos) ** 2).sum(-1)), np.abs(dist))


def test_obstacle_validation():
    with pytest.raises(ValueError, match="radius"):
        Circle((0, 0), -1)
    with pytest.raises(ValueError, match="differ"):
        Segment((1, 1), (1, 1))
    with pytest.raises(ValueError, match="xmin < xmax"):
        box_walls(1, 0, 0, 1)


def test_unit_gradient_rejects_a_field_returning_the_wrong_shape():
    from swarm_env.fields import unit_gradient

    class Broken:
        def value(self, positions, t):
            return positions[..., 0]

        def gradient(self, positions, t):
            return positions[..., 0]  # (batch, robots) instead of (batch, robots, 2)

    with pytest.raises(ValueError, match=r"Broken\.gradient returned shape"):
        unit_gradient(Broken(), np.zeros((1, 3, 2)), np.zeros(1))


def test_a_segment_with_a_subnormal_direction_finds_its_nearest_point_without_overflow_warnings():
    """Found by hypothesis: a robot's step of 2e-313 m gives a subnormal denominator, whose quotient
    overflows; that is "no crossing", not an error."""
    import warnings

    from swarm_env.obstacles import Segment

    wall = Segment((0.0, 1.0), (1.0, 1.0))
    a = np.array([[0.0, 2.2250738585e-313]])
    b = np.array([[0.0, 0.0]])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        got = wall.closest_to_segment(a, b)
    np.testing.assert_array_equal(got, a)  # the end of the step nearest to the wall
