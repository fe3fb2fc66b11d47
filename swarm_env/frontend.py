"""What every front end shares: access to its pipeline, and the one way to build that pipeline."""

from __future__ import annotations

import dataclasses
from typing import Any

from swarm_env.config import SwarmConfig
from swarm_env.control import RENAMED, ControlSpec, control_from_kwargs, renamed
from swarm_env.core import SwarmCore
from swarm_env.pipeline import SwarmPipeline
from swarm_env.tasks import Task

__all__ = ["FrontEnd", "build_pipeline"]


class FrontEnd:
    """What every front end exposes of its pipeline (``env.pipeline``)."""

    pipeline: SwarmPipeline

    @property
    def core(self) -> SwarmCore:
        """The pipeline's batched :class:`~swarm_env.core.SwarmCore`."""
        return self.pipeline.core

    @property
    def safety_filter(self) -> Any:
        """The pipeline's :class:`~swarm_env.cbf.SafetyFilter`, or None."""
        return self.pipeline.safety_filter

    @property
    def task(self) -> Task:
        """The pipeline's :class:`~swarm_env.tasks.Task`."""
        return self.pipeline.task

    @property
    def control(self) -> ControlSpec:
        """The pipeline's :class:`~swarm_env.control.ControlSpec` (gamma, condition, action map, ...)."""
        return self.pipeline.control

    @property
    def backend(self) -> str:
        """The safety filter's QP backend."""
        return self.pipeline.control.backend

    @property
    def gamma(self) -> Any:
        """The safety filter's gamma (None: no filter)."""
        return self.pipeline.control.gamma


#: Keyword names a front end routes to its :class:`~swarm_env.control.ControlSpec` (the rest are
#: :class:`~swarm_env.config.SwarmConfig` overrides).
_CONTROL_NAMES = frozenset(f.name for f in dataclasses.fields(ControlSpec)) | frozenset(RENAMED)


#: Keyword names every front end takes itself (named in the message for a misspelled keyword).
FRONT_END_NAMES = ("config", "task", "control", "max_episode_steps", "render_mode")


def build_pipeline(
    owner: str,
    config: SwarmConfig | int | None,
    task: Any,
    kwargs: dict[str, Any],
    *,
    batch_size: int = 1,
    max_episode_steps: int | None = None,
    control: ControlSpec | None = None,
    defaults: dict[str, Any] | None = None,
) -> SwarmPipeline:
    """The pipeline behind a front end, from the front end's keyword arguments.

    ``kwargs`` holds :class:`~swarm_env.control.ControlSpec` fields (``gamma``, ``condition``, ...)
    and :class:`~swarm_env.config.SwarmConfig` fields as overrides of ``config`` (a paper case or a
    config; None: Case 1); ``defaults`` are the front end's own control defaults (e.g. a filtered
    env's ``gamma``), used where neither ``control`` nor ``kwargs`` says otherwise. A misspelled
    keyword raises ``TypeError`` naming ``owner``.
    """
    overrides = renamed(owner, kwargs, stacklevel=4)
    valid = _CONTROL_NAMES | {f.name for f in dataclasses.fields(SwarmConfig)}
    for name in overrides:
        if name not in valid:
            from swarm_env.config import unknown_option_error

            raise unknown_option_error(owner, name, sorted((valid - set(RENAMED)) | set(FRONT_END_NAMES)))
    ctrl = {k: overrides.pop(k) for k in list(overrides) if k in _CONTROL_NAMES}
    if control is None:
        ctrl = {**(defaults or {}), **ctrl}
    spec = control_from_kwargs(owner, control, **ctrl)
    resolved = SwarmConfig.resolve(config, **overrides)
    return SwarmPipeline(resolved, task, batch_size=batch_size, control=spec, max_episode_steps=max_episode_steps)
