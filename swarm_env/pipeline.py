"""The one control pipeline under every front end: action map, safety filter, step, task.

:class:`SwarmPipeline` owns a batched :class:`~swarm_env.core.SwarmCore`, a
:class:`~swarm_env.tasks.Task`, the action map and an optional CBF safety filter. It works on
arrays shaped (batch, robots, ...) and returns batched observations, rewards, terminations,
truncations and infos. The PettingZoo env, the Gymnasium env and its vector env, the SB3 VecEnv
and the frequency-response sweep are thin adapters over it: none of them steps physics, calls the
filter or computes a reward itself.

Action convention (every front end):

    u_nominal = action_scale * a                 (residual=False)
    u_nominal = u_reference + action_scale * a   (residual=True: a is a correction to the base model)

``a`` is nominally in [-1, 1] per component; ``action_scale`` defaults to 32 N (the base model
needs at most ~18 N in the paper's cases, so the policy's range covers it with margin; a power of
two, so that ``reference_action * action_scale`` gives the base model's input back bit for bit).
Actions are not clipped to [-1, 1]: the physical actuator box ``config.u_max`` clips the force
(behind the filter the nominal input is clipped to the box before the QP; without it the core clips
what it applies). ``u_reference`` is the paper's controller, eq. (14) behind the filter and
eq. (2) without it, and ``infos["reference_action"]`` is it in action units (zeros in residual
mode), so stepping with it reproduces the paper's controller exactly.

>>> import numpy as np
>>> from swarm_env.pipeline import SwarmPipeline
>>> pipe = SwarmPipeline(batch_size=4, gamma=5.0)
>>> obs, infos = pipe.reset(seed=0)
>>> obs.shape, infos.robot["reference_action"].shape
((4, 20, 47), (4, 20, 2))
>>> obs, rewards, terminated, truncated, infos = pipe.step(infos.robot["reference_action"])
>>> rewards.shape, bool(infos.swarm["min_distance"].min() > 0.8)
((4, 20), True)
"""

from __future__ import annotations

import copy
import numbers
from typing import Any

import numpy as np
from gymnasium.utils import seeding
from numpy.typing import ArrayLike, NDArray

from swarm_env.base_model import base_forces, field_term
from swarm_env.config import SwarmConfig
from swarm_env.control import CONDITIONS, DEFAULT_ACTION_SCALE, DEFAULT_CONDITION, ControlSpec, GammaRange, control_from_kwargs
from swarm_env.core import SwarmCore
from swarm_env.infos import STATE_KEYS, BatchInfo, cbf_info, merge_reports, robot_cost
from swarm_env.obstacles import check_outside_obstacles
from swarm_env.step_paths import PaperStep, StepInputs
from swarm_env.tasks import StepContext, Task, Transition, make_task
from swarm_env.tasks.base import OBS_BLOCKS, situation_entries

__all__ = ["DEFAULT_ACTION_SCALE", "DEFAULT_CONDITION", "STATE_KEYS", "BatchInfo", "SwarmPipeline", "Transition"]

Array = NDArray[np.float64]


class SwarmPipeline:
    """A batch of swarms under one task, one action map and an optional CBF safety filter.

    Args:
        config: the swarm (default: the paper's Case 1); the task may adjust it (field, obstacles).
        task: a task name (``"periodic"``, ``"source"``, ``"field"``, ``"gap"``), a
            :class:`~swarm_env.tasks.Task`, or None (chosen from ``config.field``).
        batch_size: number of swarms stepped together.
        control: a :class:`~swarm_env.control.ControlSpec` (gamma, condition, backend, action_scale,
            residual, intervention_penalty, filter_options); its fields can also be given as keywords
            (``SwarmPipeline(gamma=5.0)``). Here ``gamma``, ``condition`` and ``residual`` may hold one
            value per swarm (NaN in ``gamma``: that swarm runs without the filter).
        max_episode_steps: truncate a swarm's episode after this many steps (None: never; Gymnasium's
            ``TimeLimit`` does it for the single env).
    """

    def __init__(
        self,
        config: SwarmConfig | None = None,
        task: Any = None,
        *,
        batch_size: int = 1,
        control: ControlSpec | None = None,
        max_episode_steps: int | None = None,
        **control_kwargs: Any,
    ) -> None:
        spec = control_from_kwargs("SwarmPipeline", control, **control_kwargs)
        config = SwarmConfig.paper_case(1) if config is None else config
        if not isinstance(config, SwarmConfig):
            raise TypeError(f"config must be a SwarmConfig or None, got {type(config).__name__}")
        # a copy: tasks keep per-episode state (e.g. which robots passed the gap), one per pipeline
        self.task: Task = copy.copy(make_task(task, config))
        self.config = self.task.configure(config)
        if not isinstance(self.config, SwarmConfig):
            raise TypeError(f"{type(self.task).__name__}.configure must return a SwarmConfig, got {self.config!r}")
        self.core = SwarmCore(self.config, batch_size=batch_size)
        self.batch_size = self.core.batch_size
        self.n_robots = self.core.n_robots
        if max_episode_steps is not None and (
            isinstance(max_episode_steps, bool) or not isinstance(max_episode_steps, numbers.Integral) or max_episode_steps < 1
        ):
            raise ValueError(f"max_episode_steps must be an int >= 1 or None, got {max_episode_steps!r}")
        self.max_episode_steps = None if max_episode_steps is None else int(max_episode_steps)
        self.safety_filter: Any = None
        self.filters: dict[str, Any] = {}
        self.condition = np.full(self.batch_size, DEFAULT_CONDITION, dtype=object)
        self.filtered = np.zeros(self.batch_size, dtype=np.bool_)
        self._gamma = np.full(self.batch_size, np.nan)
        self._subsets: dict[str, tuple[NDArray[np.int64], NDArray[np.bool_]]] = {}  # see set_filter
        self._step = SwarmPipeline._separate_step  # the step path, chosen in set_filter
        self._paper_step: PaperStep | None = None  # the one-kernel step's constants, see _fused_paper_step
        self._slot = np.full(self.batch_size, -1, dtype=np.int64)  # see set_filter
        self.intervention_penalty = 0.0
        self.apply_control(spec)
        self._np_random: np.random.Generator | None = None
        self.last_transition: Transition | None = None
        self._started = False

    def apply_control(self, control: ControlSpec) -> None:
        """Take ``control``'s action map and safety filter (the filter is installed, or removed, at once)."""
        if not isinstance(control, ControlSpec):
            raise TypeError(f"control must be a ControlSpec, got {type(control).__name__}")
        residual = self._per_swarm(control.residual, "residual", np.bool_)  # checked before anything changes
        drawn = isinstance(control.gamma, GammaRange)  # one gamma per swarm episode, drawn at reset
        running: ControlSpec | None = getattr(self, "control", None) if getattr(self, "_started", False) else None
        if drawn and running is not None and isinstance(running.gamma, GammaRange):
            gamma = self._gamma.copy()  # the running episodes keep the gammas they drew
        elif drawn:
            gamma = np.full(self.batch_size, control.gamma.centre)
        else:
            gamma = self._per_swarm(control.gamma if control.gamma is not None else np.nan, "gamma", np.float64)
        condition = self._per_swarm(control.condition, "condition", object)
        self._install_filter(control, gamma, condition)
        self.action_scale = control.action_scale
        self.residual = residual
        self.control = control

    def set_filter(
        self,
        gamma: ArrayLike | None,
        backend: str = "exact",
        *,
        condition: Any = DEFAULT_CONDITION,
        intervention_penalty: float = 0.0,
        **options: Any,
    ) -> None:
        """Install (or, with ``gamma=None``, remove) the CBF safety filter: :meth:`apply_control` with
        these fields of the control spec changed (``options``: its ``filter_options``)."""
        changes = {"gamma": gamma, "backend": backend, "condition": condition, "intervention_penalty": intervention_penalty}
        self.apply_control(self.control.replace(**changes, filter_options=options))

    def _per_swarm(self, value: Any, name: str, dtype: Any) -> NDArray[Any]:
        """A control field (validated by ControlSpec) as one value per swarm of this batch."""
        arr = np.asarray(value, dtype=dtype)
        if arr.ndim == 1 and arr.shape != (self.batch_size,):
            error = TypeError if dtype is np.bool_ else ValueError  # a flag's wrong shape is a wrong type, as for a bool
            raise error(f"{name} must be one value or one per swarm, shape ({self.batch_size},), got shape {arr.shape}")
        return np.broadcast_to(arr, (self.batch_size,)).copy()

    def _install_filter(self, control: ControlSpec, g: Array, cond: NDArray[Any]) -> None:
        """One :class:`~swarm_env.cbf.SafetyFilter` per condition in use, each on its own swarms, and
        the step path: the paper's condition alone, through the fused filter (numba, exact backend), on
        swarms without obstacles (their rows and f_O come from numpy) below the neighbour-list size (the
        paper's sweep) steps in one kernel; everything else maps the actions, then filters. ``g`` and
        ``cond`` are the control's gamma and condition per swarm."""
        if control.gamma is None:
            self.intervention_penalty = control.intervention_penalty
            self._paper_step = None
            self._step = SwarmPipeline._separate_step
            self.safety_filter = None
            self.filters = {}
            self._subsets = {}
            self.filtered[:] = False
            self._gamma[:] = np.nan
            return
        from swarm_env.cbf import SafetyFilter  # lazy: cvxpy/numba only where a filter is used

        on = ~np.isnan(g)
        options = {"actuator_box": self.config.u_max is not None, **control.filter_options}
        used = [c for c in CONDITIONS if np.any(on & (cond == c))] or [str(cond[0])]
        filters = {  # built before anything changes: a refused filter leaves the pipeline as it was
            c: SafetyFilter(
                self.config,
                gamma=g[on & (cond == c)] if np.any(on & (cond == c)) else 1.0,
                backend=control.backend,
                condition=c,
                **options,
            )
            for c in used
        }
        self.filters = filters
        self.intervention_penalty = control.intervention_penalty
        self._paper_step = None
        self.safety_filter = self.filters[used[0]]
        self.filtered = on
        self.condition = cond
        self._gamma = g
        # each filter's swarms, as indices into the batch and as a mask over the filtered swarms: fixed
        # until the next set_filter, so advance() does not compare the conditions every step
        subsets = {c: on & (cond == c) for c in self.filters}
        self._subsets = {c: (np.flatnonzero(sub), sub[on]) for c, sub in subsets.items() if sub.any()}
        self._slot = np.where(on, np.cumsum(on) - 1, -1).astype(np.int64)  # each filtered swarm's report row
        one_kernel = list(self._subsets) == ["paper"] and self.safety_filter._fused and not self.config.obstacles
        self._step = SwarmPipeline._fused_paper_step if one_kernel and not self.core.sparse else SwarmPipeline._separate_step

    @property
    def _paper_kernel(self) -> bool:
        """Whether the step path is the one-kernel step (set False to compare it with the separate path)."""
        return self._step is SwarmPipeline._fused_paper_step

    @_paper_kernel.setter
    def _paper_kernel(self, on: bool) -> None:
        self._step = SwarmPipeline._fused_paper_step if on else SwarmPipeline._separate_step

    @property
    def gamma(self) -> Array:
        """The filter's gamma per swarm (NaN where a swarm runs without it)."""
        return self._gamma.copy()

    @property
    def np_random(self) -> np.random.Generator:
        """The generator that draws initial states (seeded by ``reset(seed=...)``)."""
        if self._np_random is None:
            self._np_random, _ = seeding.np_random()
        return self._np_random

    @np_random.setter
    def np_random(self, rng: np.random.Generator) -> None:
        if not isinstance(rng, np.random.Generator):
            raise TypeError(f"np_random must be a numpy Generator, got {type(rng).__name__}")
        self._np_random = rng

    def _appended(self) -> list[str]:
        """The blocks after the task's own entries: "control", then "situation", where the task observes them."""
        return [name for name in OBS_BLOCKS if getattr(self.task, f"observe_{name}", False)]

    def observation_bounds(self) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
        """(low, high) of one robot's observation: the task's, then the control entries and the situation
        entries if it observes them."""
        low, high = self.task.observation_bounds(self.config)
        extra = [OBS_BLOCKS[name][1] for name in self._appended()]
        return np.concatenate([low, *(b[0] for b in extra)]), np.concatenate([high, *(b[1] for b in extra)])

    def observation_labels(self) -> list[str]:
        """A name for every entry of one robot's observation (see :meth:`observation_bounds`)."""
        labels = list(self.task.observation_labels(self.config))
        return labels + [label for name in self._appended() for label in OBS_BLOCKS[name][0]]

    def control_observation(self) -> NDArray[np.float32]:
        """The control entries of every swarm's observation, (batch, 3) float32: log10(gamma)
        clipped to [-3, 3] (0 without the filter), 1 if behind the filter, 1 under the paper condition."""
        out = np.zeros((self.batch_size, 3), dtype=np.float32)
        on = self.filtered
        out[on, 0] = np.clip(np.log10(self._gamma[on]), -3.0, 3.0)
        out[:, 1] = on
        out[:, 2] = on & (self.condition == "paper")
        return out

    def set_field(self, field: Any) -> None:
        """Replace the attractant field (the frequency-response evaluator injects eq. 19 this way)."""
        self.core.set_field(field)

    # ------------------------------------------------------------------ episodes
    def reset(
        self,
        seed: int | None = None,
        indices: ArrayLike | None = None,
        *,
        positions: ArrayLike | None = None,
        velocities: ArrayLike | None = None,
        allow_unsafe: bool = False,
    ) -> tuple[NDArray[np.float32], BatchInfo]:
        """Reset all swarms (or those at ``indices``) to the task's start state, or to given positions.

        ``seed`` reseeds :attr:`np_random` first. Returns every swarm's observation and state infos.
        A start state inside a solid obstacle is refused with ``ValueError``, and so is, for the
        swarms behind the filter, a start outside its condition's safe set (:mod:`swarm_env.safe_set`:
        a pair whose coasting segment enters the r_s disc) unless ``allow_unsafe``: from there the
        filter brakes as hard as the box allows and reports the robots (``cbf`` info ``unsafe``), but
        guarantees nothing until the swarm is back inside.
        """
        if seed is not None:
            self._np_random, _ = seeding.np_random(seed)
        if indices is not None and np.size(indices) == 0:
            indices = np.zeros(0, dtype=np.int64)
        idx = self.core._indices(indices)
        if positions is None:
            positions, v0 = self.task.initial_state(self.config, self.np_random, len(idx))
            velocities = v0 if velocities is None else velocities
        pos = self._state_array(positions, "positions", len(idx))
        vel = None if velocities is None else self._state_array(velocities, "velocities", len(idx))
        check_outside_obstacles(self.config.obstacles, pos)
        if not allow_unsafe:
            from swarm_env.safe_set import check_safe_start

            check_safe_start(self.config, self.filters, self.condition[idx], self.filtered[idx], idx, pos, vel)
        if vel is not None and self.config.u_max is not None:
            v_max = 1.01 * self.config.u_max / self.config.eta  # the observation bound (see obs_bounds)
            if np.abs(vel).max(initial=0.0) > v_max:
                raise ValueError(
                    f"velocities must be within +-1.01 u_max / eta = {v_max:g} m/s per axis (what the actuator box "
                    f"can reach and the observation space allows), got {np.abs(vel).max():g}"
                )
        self.core.reset(indices=idx, positions=pos, velocities=vel)
        if isinstance(self.control.gamma, GammaRange):  # drawn after the start states: the same starts as a fixed gamma
            self._gamma[idx] = self.control.gamma.sample(self.np_random, len(idx))
        self.task.reset(self.core, idx)
        if self.last_transition is not None and len(idx) < self.batch_size:
            self.last_transition.u_applied[idx] = 0.0  # nothing applied yet in the new episodes
        else:
            self.last_transition = None
        self._started = True
        obs = self.observe()
        low, _ = self.observation_bounds()
        if obs.shape != (self.batch_size, self.n_robots, low.shape[0]):
            raise ValueError(
                f"{type(self.task).__name__}.observe returned shape {obs.shape}, but its observation_bounds give "
                f"{low.shape[0]} entries per robot: expected {(self.batch_size, self.n_robots, low.shape[0])}"
            )
        return obs, self.state_infos()

    def _state_array(self, value: ArrayLike, name: str, k: int) -> Array:
        arr = np.asarray(value, dtype=np.float64)
        shape = (k, self.n_robots, 2)
        try:
            return np.broadcast_to(arr, shape)
        except ValueError:
            raise ValueError(f"{name} must broadcast to (swarms reset, robots, 2) = {shape}, got shape {arr.shape}") from None

    # ------------------------------------------------------------------ the step path
    def reference_forces(self) -> Array:
        """The paper's controller in newtons at the current state: eq. (14) for filtered swarms, eq. (2) otherwise."""
        return base_forces(self.core).reference(self.filtered)

    def reference_actions(self) -> Array:
        """:meth:`reference_forces` in action units (zeros for residual swarms), (batch, robots, 2)."""
        ref = self.reference_forces() / self.action_scale
        return np.where(self.residual[:, None, None], 0.0, ref)

    def _checked_actions(self, actions: ArrayLike, name: str = "actions") -> Array:
        a = np.ascontiguousarray(actions, dtype=np.float64)
        if a.shape != self.core.positions.shape:
            raise ValueError(f"{name} must have shape {self.core.positions.shape} (batch, robots, 2), got {a.shape}")
        if not np.isfinite(a).all():
            raise ValueError(f"{name} must be finite (got NaN or inf)")
        return a

    def nominal_forces(self, actions: ArrayLike) -> Array:
        """The action map: actions (batch, robots, 2) to the nominal input in newtons."""
        a = self._checked_actions(actions)
        u = self.action_scale * a
        if self.residual.any():
            u = np.where(self.residual[:, None, None], self.reference_forces() + u, u)
        return u

    def advance(self, actions: ArrayLike) -> Transition:
        """Map, filter and apply ``actions`` for one control period with the step path ``set_filter`` chose.

        Computes no observation or reward (the sweep needs neither); :meth:`step` adds them.
        """
        if not self._started:
            raise RuntimeError("step() before reset(): call reset(seed=...) first")
        core = self.core
        prev_positions = core.positions
        prev_direction = core.field_direction()
        got = self._step(self, actions)
        applied = core.step(got.u)
        filtered = self.filtered.copy()
        tr = Transition(prev_positions, prev_direction, got.u_nominal, applied, got.report, filtered, prev_pairs=got.pairs)
        self.last_transition = tr
        return tr

    def _separate_step(self, actions: ArrayLike) -> StepInputs:
        """The separate step path: the action map, then each filter on its swarms."""
        u_nominal = self.nominal_forces(actions)
        core = self.core
        pairs = core.pair_summary() if self.residual.any() else None  # the action map's base model used them
        report = None
        u = u_nominal
        on = self.filtered
        if self.filters and on.all() and len(self.filters) == 1:
            u, report = self.safety_filter.filter(
                core.positions,
                core.velocities,
                u_nominal,
                gamma=self._gamma,
                geometry=core.cache.geometry,
                neighbours=core.neighbours if core.sparse else None,
            )
        elif self.filters and on.any():
            u = u_nominal.copy()
            parts = []
            for name, (idx, in_on) in self._subsets.items():
                flt = self.filters[name]
                u[idx], rep = flt.filter(core.positions[idx], core.velocities[idx], u_nominal[idx], gamma=self._gamma[idx])
                parts.append((in_on, rep))
            report = parts[0][1] if len(parts) == 1 else merge_reports(parts, int(on.sum()))
        return StepInputs(u, u_nominal, report, pairs)

    def _fused_paper_step(self, actions: ArrayLike) -> StepInputs:
        """The one-kernel step path (:class:`swarm_env.step_paths.PaperStep`, built on the first step after
        ``set_filter``): the separate path's bits in one pass over the pairs. A core told not to use numba
        after ``set_filter`` takes the separate path."""
        core = self.core
        if not core.use_numba:
            return self._separate_step(actions)
        if self._paper_step is None:
            filt = self.safety_filter
            self._paper_step = PaperStep(self.config, box=filt.actuator_box, rho=filt.relaxation_weight)
        a, f_P = self._checked_actions(actions), field_term(core)
        state = (core.positions, core.velocities)
        return self._paper_step(*state, a, self.action_scale, self.residual, self.filtered, self._slot, self._gamma, f_P)

    def intervention(self, actions: ArrayLike) -> Array:
        """How much the filter would change ``actions`` at the current state, per robot (batch, robots), in
        action units: ||u_safe - u_nominal|| / action_scale, as the step's ``cbf`` info and the intervention
        penalty count it (0 where a swarm is not filtered). Nothing is stepped."""
        if not self._started:
            raise RuntimeError("intervention() before reset(): call reset(seed=...) first")
        got = self._step(self, actions)
        core = self.core
        probe = Transition(core.positions, core.field_direction(), got.u_nominal, got.u, got.report, self.filtered.copy())
        cbf = cbf_info(probe, self.n_robots, self.action_scale)
        return np.zeros((self.batch_size, self.n_robots)) if cbf is None else cbf[1]["intervention"]

    def step(
        self, actions: ArrayLike, penalty_reference: ArrayLike | None = None
    ) -> tuple[NDArray[np.float32], Array, NDArray[np.bool_], NDArray[np.bool_], BatchInfo]:
        """One control period for every swarm: ``(obs, rewards (batch, robots), terminated, truncated, infos)``.

        ``penalty_reference``: other actions (batch, robots, 2), e.g. the hand-written controller a
        residual policy corrects; the intervention penalty then counts only the filter's change beyond what
        it would make of these at the same state, max(0, I(actions) - I(reference)) (:meth:`intervention`).
        """
        reference = None
        if penalty_reference is not None:
            ref = self._checked_actions(penalty_reference, "penalty_reference")
            reference = self.intervention(ref) if self.intervention_penalty else None
        tr = self.advance(actions)
        ctx = StepContext(**vars(tr), core=self.core, action_scale=self.action_scale)
        self.task.update(ctx)
        rewards = np.asarray(self.task.reward(ctx), dtype=np.float64)
        if rewards.shape != (self.batch_size, self.n_robots):
            raise ValueError(f"{type(self.task).__name__}.reward returned shape {rewards.shape}, expected (batch, robots)")
        if not np.all(np.isfinite(rewards)):
            raise ValueError(f"{type(self.task).__name__}.reward returned non-finite rewards (NaN or inf)")
        cbf = cbf_info(tr, self.n_robots, self.action_scale)
        if self.intervention_penalty and cbf is not None:
            excess = cbf[1]["intervention"] if reference is None else np.maximum(cbf[1]["intervention"] - reference, 0.0)
            rewards = rewards - self.intervention_penalty * excess
        terminated = np.asarray(self.task.terminated(ctx), dtype=np.bool_).reshape(self.batch_size)
        if self.max_episode_steps is None:
            truncated = np.zeros(self.batch_size, dtype=np.bool_)
        else:
            truncated = (self.core.steps >= self.max_episode_steps) & ~terminated
        infos = self.state_infos()
        infos.robot["applied_force"] = tr.u_applied
        # the safety cost (swarm_env.infos.robot_cost), with the filter's obstacle distance (r_s / 2 unless set)
        infos.robot["cost"] = robot_cost(self.core, self.control.filter_options.get("obstacle_distance"))
        infos.swarm["cost"] = infos.robot["cost"].sum(axis=1)
        for key, value in self.task.info(ctx).items():
            if key in infos.swarm or key in infos.robot or key == "cbf":
                raise ValueError(f"{type(self.task).__name__}.info key {key!r} clashes with the pipeline's own info")
            infos.swarm[key] = np.asarray(value).reshape(self.batch_size)
        if cbf is not None:
            infos.swarm["cbf"], infos.robot["cbf"] = cbf
        return self.observe(), rewards, terminated, truncated, infos

    # ------------------------------------------------------------------ views of the state
    def observe(self) -> NDArray[np.float32]:
        """Every robot's observation from the task, (batch, robots, obs_dim) float32, then the control
        entries (:meth:`control_observation`) where the task's ``observe_control`` is set, then the
        situation entries (:meth:`situation_observation`) where its ``observe_situation`` is."""
        obs = self.task.observe(self.core)
        make = {"control": lambda: np.broadcast_to(self.control_observation()[:, None, :], (*obs.shape[:2], 3)),
                "situation": self.situation_observation}  # fmt: skip
        parts = [make[name]() for name in self._appended()]
        return np.concatenate([obs, *parts], axis=-1) if parts else obs

    def situation_observation(self) -> NDArray[np.float32]:
        """The situation entries of every robot's observation (:func:`~swarm_env.tasks.base.situation_entries`)."""
        return situation_entries(self.core, self.task.origin())

    def state_infos(self) -> BatchInfo:
        """Infos that depend on the state only (no step): reference action, distances, time."""
        core = self.core
        return BatchInfo(
            swarm={
                "min_distance": core.min_distance(),
                "collisions": core.collisions().astype(np.int64),
                "time": core.time.copy(),
            },
            robot={"reference_action": self.reference_actions()},
        )

    def state(self) -> Array:
        """Positions and velocities of every robot, (batch, robots, 4): x, y, v_x, v_y."""
        return self.core.state()
