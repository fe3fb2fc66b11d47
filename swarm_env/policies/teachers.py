"""The hand-written controllers a training can start from (the warm start) or correct (``residual_to``)."""

from __future__ import annotations

from typing import Any

from swarm_env.policies.base import ConvoyPolicy, FieldPolicy
from swarm_env.policies.dock import DockPolicy

__all__ = ["TEACHERS", "teacher_policy"]

#: The convoy's rules added after runs were saved with it, as the argument pairs that turn each off
#: (None, None): the rejoin gate, the back-off, keeping clear.
_LATER_RULES = (("rejoin_start", "rejoin_full"), ("backoff", "backoff_full"), ("clear_stop", "clear_free"))

#: The hand-written controllers a training can start from (the warm start) or correct (``residual_to``);
#: ``"dock"`` (:class:`~swarm_env.policies.DockPolicy`) needs the situation entries in the observation.
TEACHERS = ("convoy", "field", "dock")


def teacher_policy(name: str, params: dict[str, Any] | None = None) -> Any:
    """The hand-written controller of ``name`` (one of :data:`TEACHERS`), batched, its ``residual`` off;
    ``params``: the convoy's or dock's arguments (:meth:`ConvoyPolicy.params`, :meth:`DockPolicy.params`;
    None: the defaults; a record without the convoy's rejoin distances, back-off or keeping clear, or
    without dock's giving way or its slots per gamma, as runs saved before them have: without them; so ``{}`` is
    dock without giving way and with a fixed row, None dock as it is now)."""
    if name not in TEACHERS:
        raise ValueError(f"a hand-written teacher is one of {list(TEACHERS)}, got {name!r}")
    if name == "dock":  # a record from before dock gave way in the queue (or cut its row at low gamma): without it
        if params is not None and "give_way" not in params:
            params = {**params, "give_way": None}
        if params is not None and "slot_rate" not in params:  # it docked from gamma 0.85 then
            params = {"gammas": (0.85, 3.5), **params, "slot_rate": None}
        return DockPolicy(**(params or {}))
    if name == "field":
        if params:
            raise ValueError(f"the field teacher takes no params, got {params!r}")
        return FieldPolicy()
    for pair in _LATER_RULES:  # a record from before a rule: the convoy without it
        if params is not None and pair[0] not in params:
            params = {**params, **dict.fromkeys(pair)}
    return ConvoyPolicy(**(params or {}))
