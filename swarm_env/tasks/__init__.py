"""Tasks (scenarios): initial state, field and obstacles, observations, rewards, termination, info.

Built-ins, by name (``task="..."`` in every front end):

* ``"periodic"``: :class:`PeriodicTask`, the paper's periodic field (19) and Cases 1-3;
* ``"source"``: :class:`SourceTask`, climb a static field to its source;
* ``"gap"``: :class:`GapTask`, pass a gap narrower than the swarm (the paper's motivation);
* ``"field"``: :class:`FieldTask`, follow whatever field the configuration names.

``task=None`` picks from the configuration's field: "source" for a source field, "periodic" for
the periodic one, "field" otherwise. A task of your own is one :class:`Task` subclass; pass an
instance (``task=MyTask()``) or register a name with :func:`register_task`.
"""

from __future__ import annotations

from typing import Any

from swarm_env.config import SwarmConfig
from swarm_env.fields import PeriodicField, SourceField
from swarm_env.tasks.base import StepContext, Task, Transition
from swarm_env.tasks.builtin import (
    FieldTask,
    PeriodicTask,
    RewardWeights,
    SourceTask,
    field_climb,
    field_following_reward,
    forcing_field,
    fragmented,
    free_step,
)
from swarm_env.tasks.gap import GapTask
from swarm_env.tasks.observations import local_observations, obs_bounds, obs_dim, obs_labels

__all__ = [
    "TASKS",
    "TASK_EPISODE_STEPS",
    "FieldTask",
    "GapTask",
    "PeriodicTask",
    "RewardWeights",
    "SourceTask",
    "StepContext",
    "Task",
    "Transition",
    "field_climb",
    "field_following_reward",
    "forcing_field",
    "fragmented",
    "free_step",
    "local_observations",
    "make_task",
    "obs_bounds",
    "obs_dim",
    "obs_labels",
    "register_task",
]

#: Episode length per task when none is given (control periods): the gap needs the time to pass.
TASK_EPISODE_STEPS = {"gap": 1000, "periodic": 500, "source": 500, "field": 500}

#: Task classes by name.
TASKS: dict[str, type[Task]] = {"periodic": PeriodicTask, "source": SourceTask, "gap": GapTask, "field": FieldTask}


def register_task(name: str, cls: type[Task]) -> None:
    """Make ``task=name`` build ``cls()`` in every front end."""
    if not (isinstance(cls, type) and issubclass(cls, Task)):
        raise TypeError(f"register_task needs a Task subclass, got {cls!r}")
    if not isinstance(name, str) or not name:
        raise ValueError(f"task name must be a non-empty string, got {name!r}")
    TASKS[name] = cls


def make_task(task: Any, config: SwarmConfig) -> Task:
    """A :class:`Task` from a name, an instance, or None (chosen from ``config.field``)."""
    if isinstance(task, Task):
        return task
    if task is None:
        field = config.make_field()
        if isinstance(field, SourceField):
            return SourceTask()
        return PeriodicTask() if isinstance(field, PeriodicField) else FieldTask()
    if isinstance(task, str):
        if task not in TASKS:
            raise ValueError(f"task must be one of {sorted(TASKS)} or a Task instance, got {task!r}")
        return TASKS[task]()
    raise TypeError(f"task must be a task name ({sorted(TASKS)}), a Task instance or None, got {type(task).__name__}")
