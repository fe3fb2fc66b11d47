"""The protocol's targets in docs/rl.md: each learned controller's runs and the hand-written controllers held to
them, every number from the evaluation's rows (docs/make_rl.py writes the lines)."""

from __future__ import annotations

import pandas as pd
from rl_measurements import GAMMAS

#: Round-off allowed against a target: success values are fractions of the 20 robots, and their means carry it.
TOL = 1e-9


def done_when(ev: pd.DataFrame, summary: pd.DataFrame, c: str = "ppo") -> list[str]:
    """The issue's acceptance checks for the learned controller ``c``, pooled and seed by seed (each of its runs is
    held to every target on its own 20 episodes per gamma), computed from the rows (nothing typed in by hand)."""
    from swarm_env.evaluation.stats import iqm as iqm_of

    ppo = ev[ev["controller"] == c]
    if ppo.empty:
        return []
    base = ev[ev["controller"] == "base"].groupby("gamma")["success"].mean()
    base_inter = ev[ev["controller"] == "base"].groupby("gamma")["interventions"].mean()
    by_seed = ppo.groupby(["run", "gamma"])
    per_seed = by_seed["success"].mean().unstack()
    margin = per_seed.sub(base, axis=1)
    high = [g for g in GAMMAS[1:] if g in margin]
    seed_iqm = by_seed["success"].apply(lambda x: iqm_of(x.to_numpy())).unstack()
    seed_frag = by_seed["fragmented"].mean().unstack()
    seed_inter = by_seed["interventions"].mean().unstack()
    inter_ok = (seed_inter[[g for g in high if g >= 5]] <= 0.30 + TOL).all(axis=1) & (seed_inter < base_inter).all(axis=1)
    margin_ok, iqm_ok = (margin[high] >= 0.3 - TOL).all(axis=1), (seed_iqm[high] >= 0.8 - TOL).all(axis=1)
    frag_ok = (seed_frag[high] <= 0.05 + TOL).all(axis=1)
    safe = ppo.groupby("run")["collisions"].sum() == 0
    ok_high = margin_ok & iqm_ok & frag_ok & inter_ok & safe
    ok_all = (margin >= 0.3 - TOL).all(axis=1) & iqm_ok & (seed_frag <= 0.05 + TOL).all(axis=1) & inter_ok & safe
    n = len(per_seed)
    iqm = summary[summary["controller"] == c].set_index("gamma")["iqm"]
    who = "PPO" if c == "ppo" else f"`{c}`"
    frag = ppo.groupby("gamma")["fragmented"].mean()
    inter = ppo.groupby("gamma")["interventions"].mean()

    def per_gamma(values: pd.Series, fmt: str) -> str:
        return " / ".join(format(values.get(g, float("nan")), fmt) for g in GAMMAS)

    return [
        f"* {who}: seeds with success >= the base model's + 0.3 at every gamma: **{int((margin >= 0.3 - TOL).all(axis=1).sum())} "
        f"of {n}** (per-seed margins over the base model: min {margin.min().min():+.2f}, max {margin.max().max():+.2f}); "
        f"at every gamma >= 1: {int(margin_ok.sum())} of {n}; per gamma: "
        + ", ".join(f"{g:g}: {int((margin[g] >= 0.3 - TOL).sum())}" for g in GAMMAS if g in margin)
        + ".",
        f"* {who}: IQM success at gamma >= 1 (all runs' episodes): "
        + ", ".join(f"{g:g}: **{iqm.get(g, float('nan')):.2f}**" for g in GAMMAS[1:])
        + f" (wanted >= 0.8); seeds whose own IQM is >= 0.8 at every gamma >= 1: {int(iqm_ok.sum())}"
        f" of {n}.",
        f"* Collisions of {who} behind the filter: **{int(ppo['collisions'].sum())}**; episodes fragmented at gamma "
        f"0.5 / 1 / 5 / 20: **{per_gamma(frag, '.0%')}** (wanted <= 5 %); seeds with at most 5 % at every gamma >= 1: "
        f"{int(frag_ok.sum())} of {n}.",
        f"* Share of {who}'s inputs the filter changes at gamma 0.5 / 1 / 5 / 20: {per_gamma(inter, '.2f')} (base "
        f"{per_gamma(base_inter, '.2f')}; wanted <= 0.30 at gamma >= 5 and below the base model's everywhere); seeds "
        f"that meet it: {int(inter_ok.sum())} of {n}.",
        f"* {who}: seeds that meet every target at gamma >= 1 (margin, own IQM, fragmented, filter, no collision): "
        f"**{int(ok_high.sum())} of {n}**; at every gamma (the margin and at most 5 % fragmented at gamma "
        f"{GAMMAS[0]:g} too): **{int(ok_all.sum())} of {n}**.",
    ]


def hand_written_targets(ev: pd.DataFrame, names: tuple[str, ...]) -> list[str]:
    """The protocol's targets applied to hand-written controllers (one run each), from the rows."""
    g = ev.groupby(["controller", "gamma"])
    succ, frag, inter = g["success"].mean(), g["fragmented"].mean(), g["interventions"].mean()

    def row(c: str, values: pd.Series, fmt: str) -> str:
        return " / ".join(format(values.get((c, x), float("nan")), fmt) for x in GAMMAS)

    from swarm_env.evaluation.stats import iqm

    success_iqm = g["success"].apply(lambda x: iqm(x.to_numpy()))
    lines = []
    for c in names:
        if (c, GAMMAS[0]) not in succ.index:
            continue
        margin = pd.Series({(c, x): succ[(c, x)] - succ[("base", x)] for x in GAMMAS})
        high = " / ".join(f"{success_iqm[(c, x)]:.2f}" for x in GAMMAS if x >= 1)
        lines.append(
            f"* The hand-written `{c}` against the same targets (one deterministic run, gamma 0.5 / 1 / 5 / 20): "
            f"success minus the base model's {row(c, margin, '+.2f')} (wanted >= +0.30), IQM success at gamma "
            f"{' / '.join(f'{x:g}' for x in GAMMAS if x >= 1)} {high} (wanted >= 0.8), episodes fragmented "
            f"{row(c, frag, '.0%')} (wanted <= 5 %), filter changes {row(c, inter, '.2f')} (wanted <= 0.30 at gamma >= 5 "
            f"and below the base model's {row('base', inter, '.2f')})."
        )
    return lines
