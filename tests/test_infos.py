"""BatchInfo's per-swarm views: what the Gymnasium env and the SB3 swarm slots report per swarm."""

from __future__ import annotations

import numpy as np

from swarm_env.infos import BatchInfo


def _batch() -> BatchInfo:
    return BatchInfo(
        swarm={"time": np.array([0.1, 0.2]), "collisions": np.array([0, 3]), "cost": np.array([3.0, 12.0]),
               "cbf": {"n_fallback": np.array([1, 0])}},
        robot={"cost": np.arange(6.0).reshape(2, 3), "reference_action": np.arange(12.0).reshape(2, 3, 2),
               "cbf": {"min_h": np.arange(6.0).reshape(2, 3) + 10}},
    )  # fmt: skip


def test_swarm_views_give_each_swarm_its_scalars_and_its_own_rows():
    views = _batch().swarm_views()
    assert len(views) == 2
    assert views[1]["time"] == 0.2
    assert type(views[1]["collisions"]) is int  # Python scalars, as .item() gives them
    assert views[1]["collisions"] == 3
    np.testing.assert_array_equal(views[1]["cost"], [3.0, 4.0, 5.0])  # the robot's own cost, not the swarm's
    np.testing.assert_array_equal(views[0]["reference_action"], [[0, 1], [2, 3], [4, 5]])
    assert views[0]["cbf"]["n_fallback"] == 1
    np.testing.assert_array_equal(views[1]["cbf"]["min_h"], [13.0, 14.0, 15.0])


def test_a_swarm_view_is_a_copy_the_next_step_does_not_overwrite():
    info = _batch()
    view = info.swarm_view(1)
    info.robot["cost"][1, 0] = -1.0  # the pipeline reuses its buffers
    info.robot["cbf"]["min_h"][1, 0] = -1.0
    assert view["cost"][0] == 3.0
    assert view["cbf"]["min_h"][0] == 13.0
    assert view.keys() == info.swarm_views()[1].keys()
    assert BatchInfo().swarm_view(0) == {}
    assert "cbf" not in BatchInfo(swarm={"time": np.zeros(2)}).swarm_view(0)
