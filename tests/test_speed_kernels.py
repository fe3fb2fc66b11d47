"""The neighbourhood kernels (swarm_env.kernels.neighbourhood) against the numpy paths they replace:
the observation's neighbour block to the bit (dense and sparse), the reward's neighbour terms (counts
exactly, the deviation sum to round-off), the connected components exactly, and the SB3 slot infos."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import swarm_env.neighbours as nbm
from swarm_env import SwarmConfig, SwarmCore
from swarm_env.kernels.jit import HAVE_NUMBA
from swarm_env.metrics import connected_components
from swarm_env.tasks import builtin
from swarm_env.tasks import observations as obsm

needs_numba = pytest.mark.skipif(not HAVE_NUMBA, reason="numba not installed or disabled")


@st.composite
def swarms(draw: st.DrawFn) -> tuple[SwarmConfig, np.ndarray, np.ndarray]:
    """A batch of swarms on a coarse lattice (so that many distances tie exactly), with spread from
    all robots within r_v of each other to none, K above and below the number of robots."""
    n = draw(st.integers(2, 12))
    k = draw(st.integers(1, 10))
    b = draw(st.integers(1, 3))
    step = draw(st.sampled_from([0.25, 0.5, 0.75, 1.5, 3.0]))
    cells = draw(st.integers(1, 6))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    pos = rng.integers(0, cells, size=(b, n, 2)) * step + rng.integers(0, 2, size=(b, 1, 2)) * 0.1
    vel = np.round(rng.normal(size=(b, n, 2)), 2)
    return SwarmConfig.paper_case(1, n_robots=n, n_neighbors=k), pos, vel


def _core(cfg: SwarmConfig, pos: np.ndarray, vel: np.ndarray, numba: bool) -> SwarmCore:
    core = SwarmCore(cfg, batch_size=pos.shape[0])
    core.reset(np.random.default_rng(0))
    core.set_state(pos, vel)
    core.use_numba = numba
    return core


@needs_numba
@settings(max_examples=150, deadline=None)
@given(swarms())
def test_dense_block_kernel_matches_numpy_bit_for_bit(sw: tuple[SwarmConfig, np.ndarray, np.ndarray]) -> None:
    cfg, pos, vel = sw
    kk = min(cfg.n_neighbors, cfg.n_robots - 1)
    core = _core(cfg, pos, vel, numba=True)
    ref = obsm._nearest_dense(core, kk)
    got = obsm._nearest_dense_numba(core, kk)
    assert got.shape == ref.shape
    assert np.array_equal(got, ref)
    numpy_obs = obsm.local_observations(_core(cfg, pos, vel, numba=False))
    assert np.array_equal(obsm.local_observations(core), numpy_obs)


@settings(max_examples=100, deadline=None)
@given(swarms())
def test_sparse_block_matches_dense_bit_for_bit(sw: tuple[SwarmConfig, np.ndarray, np.ndarray]) -> None:
    cfg, pos, vel = sw
    kk = min(cfg.n_neighbors, cfg.n_robots - 1)
    ref = obsm._nearest_dense(_core(cfg, pos, vel, numba=False), kk)
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(nbm, "SPARSE_MIN_ROBOTS", 1)
        core = _core(cfg, pos, vel, numba=False)
        assert core.sparse
        assert np.array_equal(obsm._nearest_sparse(core, kk), ref)
        if HAVE_NUMBA:
            assert np.array_equal(obsm._nearest_sparse_numba(core, kk), ref)


@needs_numba
@settings(max_examples=150, deadline=None)
@given(swarms())
def test_neighbour_terms_and_components_kernels(sw: tuple[SwarmConfig, np.ndarray, np.ndarray]) -> None:
    cfg, pos, vel = sw
    fast, slow = _core(cfg, pos, vel, numba=True), _core(cfg, pos, vel, numba=False)
    count, dev, close = builtin._neighbour_terms(fast)
    count0, dev0, close0 = builtin._neighbour_terms(slow)
    assert np.array_equal(count, count0)
    assert np.array_equal(close, close0)
    np.testing.assert_allclose(dev, dev0, rtol=1e-12, atol=0)
    assert np.array_equal(builtin.fragmented(fast), builtin.fragmented(slow))
    assert np.array_equal(fast.cache.components, connected_components(slow.geometry.dist, cfg.r_v))


def test_empty_neighbourhoods_and_a_single_robot() -> None:
    """Robots farther apart than r_v: every neighbour slot is zero, no neighbour terms, one component
    per robot; two robots and K = 5 fill one slot each."""
    cfg = SwarmConfig.paper_case(1, n_robots=4, n_neighbors=3)
    pos = np.array([[[0.0, 0.0], [10.0, 0.0], [0.0, 10.0], [10.0, 10.0]]])
    for numba in (False, True) if HAVE_NUMBA else (False,):
        core = _core(cfg, pos, np.ones_like(pos), numba)
        obs = obsm.local_observations(core)
        assert np.all(obs[..., 4 : 4 + 15] == 0.0)
        count, dev, close = builtin._neighbour_terms(core)
        assert np.all(count == 0) and np.all(dev == 0.0) and np.all(close == 0)
        assert builtin.fragmented(core).tolist() == [True]
        assert core.cache.components.tolist() == [4]
    two = SwarmConfig.paper_case(1, n_robots=2, n_neighbors=5)  # fewer robots than K: one slot
    for numba in (False, True) if HAVE_NUMBA else (False,):
        core = _core(two, np.array([[[0.0, 0.0], [1.0, 0.0]]]), np.zeros((1, 2, 2)), numba)
        assert obsm.local_observations(core)[0, :, 4:9].tolist() == [[1, 0, 0, 0, 1], [-1, 0, 0, 0, 1]]
        assert obsm.local_observations(core)[0, :, 9:-3].tolist() == [[0.0] * 20] * 2
        assert builtin.fragmented(core).tolist() == [False]


def test_slot_infos_are_the_agents_dicts() -> None:
    """The SB3 slot infos hold what BatchInfo.agents gives per robot, the filter report reduced to cbf_fallback."""
    pytest.importorskip("stable_baselines3")
    from swarm_env.rl import RobotSlotVecEnv

    env = RobotSlotVecEnv(2, max_episode_steps=5)
    env.seed(0)
    env.reset()
    _, _, _, infos = env.step(env.reference_actions())
    batch = env.pipeline.step(env.reference_actions().reshape(2, 20, 2))[-1]
    slots = env._slot_infos(batch)
    agents = [a for b in range(2) for a in batch.agents(b)]
    assert len(slots) == len(agents) == 40 == len(infos)
    for slot, agent in zip(slots, agents):
        report = agent.pop("cbf")
        assert slot.pop("cbf_fallback") == report["fallback"]
        assert list(slot) == list(agent)
        for key, value in agent.items():
            assert np.array_equal(slot[key], value), key
            assert type(slot[key]) is type(value), key
