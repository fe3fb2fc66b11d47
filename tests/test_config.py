import dataclasses

import numpy as np
import pytest

from swarm_env import RewardWeights, SwarmConfig
from swarm_env.config import make_layout


def test_defaults_are_table_1():
    c = SwarmConfig()
    table1 = {"m": 1, "eta": 20, "k_F": 40, "k_P": 4, "r_c": 1, "r_s": 0.8, "r_v": 1.5, "A": 0.01, "wavelength": 32}
    for name, value in table1.items():
        assert getattr(c, name) == value, name
    assert c.T_c == 0.02
    assert c.n_robots == 20


@pytest.mark.parametrize(
    ("case", "n", "eta", "layout", "shape"),
    [(1, 20, 20.0, "square", (5, 4)), (2, 36, 20.0, "rectangle", (9, 4)), (3, 20, 5.0, "square", (5, 4))],
)
def test_paper_cases(case, n, eta, layout, shape):
    c = SwarmConfig.paper_case(case)
    assert (c.n_robots, c.eta, c.layout, c.field, c.init_noise) == (n, eta, layout, "periodic", 0.1)
    assert c.grid_shape() == shape
    pos = make_layout(c)
    assert pos.shape == (n, 2)
    # grid at spacing r_c, centred
    assert pos.min(axis=0) == pytest.approx(-pos.max(axis=0))
    d = ((pos[:, None] - pos[None]) ** 2).sum(-1) ** 0.5
    d[range(n), range(n)] = 9
    assert d.min() == pytest.approx(c.r_c)


def test_paper_case_overrides_and_bad_case():
    assert SwarmConfig.paper_case(3, field_period=2.0).field_period == 2.0
    assert SwarmConfig.paper_case(1, field="none", init_noise=0.0).field == "none"
    with pytest.raises(ValueError, match="case must be 1, 2 or 3"):
        SwarmConfig.paper_case(4)


@pytest.mark.parametrize(
    ("kwargs", "exc", "match"),
    [
        ({"m": 0}, ValueError, "m must be > 0"),
        ({"eta": -1.0}, ValueError, "eta must be > 0"),
        ({"T_c": 0.0}, ValueError, "T_c must be > 0"),
        ({"r_s": 1.0}, ValueError, r"r_s must be in \(0, r_c\)"),
        ({"r_s": 1.2}, ValueError, "r_s must be in"),
        ({"r_v": 0.5}, ValueError, "r_v must be > r_s"),
        ({"n_robots": 1}, ValueError, "n_robots must be >= 2"),
        ({"n_robots": 2.5}, TypeError, "n_robots must be an int"),
        ({"layout": "triangle"}, ValueError, "layout must be one of"),
        ({"field": "odour"}, ValueError, "field must be one of"),
        ({"m": "heavy"}, TypeError, "m must be a real number"),
        ({"m": float("nan")}, ValueError, "m must be finite"),
        ({"u_max": 0.0}, ValueError, "u_max must be > 0"),
        ({"max_steps": 0}, ValueError, "max_steps must be >= 1"),
        ({"k_F": -1}, ValueError, "k_F must be >= 0"),
        ({"layout_shape": (2, 2)}, ValueError, "has 4 places"),
        ({"initial_positions": ((0, 0), (1, 0))}, ValueError, "initial_positions must be finite with shape"),
        ({"obstacles": (object(),)}, TypeError, "nearest_point"),
    ],
)
def test_invalid_values_name_the_field(kwargs, exc, match):
    with pytest.raises(exc, match=match):
        SwarmConfig(**kwargs)


def test_misspelled_option_is_an_error_with_suggestion():
    with pytest.raises(TypeError, match="'eta'"):
        SwarmConfig().replace(etaa=3.0)
    with pytest.raises(TypeError):
        SwarmConfig(etaa=3.0)


def test_config_is_frozen_and_reward_validated():
    c = SwarmConfig()
    with pytest.raises(dataclasses.FrozenInstanceError):
        c.m = 2.0
    with pytest.raises(TypeError, match=r"reward\.progress"):
        RewardWeights(progress="a lot")


def test_u_max_none_allowed():
    assert SwarmConfig(u_max=None).u_max is None


@pytest.mark.parametrize("layout", ["square", "rectangle", "hexagonal", "ring", "random"])
def test_layouts_keep_spacing(layout, rng):
    c = SwarmConfig(n_robots=13, layout=layout)
    pos = make_layout(c, rng)
    d = ((pos[:, None] - pos[None]) ** 2).sum(-1) ** 0.5
    d[range(13), range(13)] = 9
    assert d.min() >= c.r_c * 0.999


def test_parse_overrides_types_values_like_the_python_api():
    from swarm_env.config import parse_overrides

    got = parse_overrides(["eta=5", "u_max=none", "normalize_gradient=false", "layout=hexagonal", "layout_center=(8, 0)"])
    assert got == {"eta": 5.0, "u_max": None, "normalize_gradient": False, "layout": "hexagonal", "layout_center": (8.0, 0.0)}
    assert isinstance(got["eta"], float)
    assert SwarmConfig.paper_case(1, **got).eta == 5.0
    with pytest.raises(ValueError, match="given twice"):
        parse_overrides(["m=1", "m=2"])


def test_layout_center_moves_the_layout_without_changing_its_shape():

    c0 = SwarmConfig.paper_case(1)
    c8 = c0.replace(layout_center=(8, 0))
    np.testing.assert_array_equal(make_layout(c8) - make_layout(c0), np.tile([8.0, 0.0], (20, 1)))
    with pytest.raises(ValueError, match="layout_center"):
        c0.replace(layout_center=(np.nan, 0))
