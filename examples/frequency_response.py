"""Deformability of your own controller vs the paper's, with the batched frequency sweep.

A controller is any function of the robots' local observations (swarms, robots, obs_dim) returning
actions (swarms, robots, 2) in the envs' convention (force = action_scale * action, 32 N per unit):
here a "stiff" variant of the base model that adds velocity damping.

    python examples/frequency_response.py [--trials 2] [--out results/example]
"""

from __future__ import annotations

import argparse

import numpy as np

from swarm_env import DEFAULT_ACTION_SCALE
from swarm_env.evaluation import Controller, frequency_sweep


def damped_policy(obs: np.ndarray) -> np.ndarray:
    """Follow the field direction (obs[..., 2:4]) at the base model's k_P = 4 N, damp own velocity (10 N s/m)."""
    force = 4.0 * obs[..., 2:4].astype(np.float64) - 10.0 * obs[..., 0:2].astype(np.float64)
    return force / DEFAULT_ACTION_SCALE  # newtons to action units


def main(argv: list[str] | None = None):
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--trials", type=int, default=2)
    p.add_argument("--omegas", type=float, nargs="+", default=[0.3, 1.0, 3.0])
    p.add_argument("--out", default=None, help="folder for results.csv and the plot (default: none)")
    args = p.parse_args(argv)
    controllers = [
        Controller("base, no CBF", "base", None),
        Controller("base + CBF (gamma=5)", "base", 5.0),
        Controller("damped + CBF (gamma=5)", damped_policy, 5.0),
    ]
    res = frequency_sweep(controllers, case=1, omegas=args.omegas, trials=args.trials, out=args.out, progress=False)
    for r in res:
        print(f"{r.name:<24} rho_Tf: " + "  ".join(f"{w:g} rad/s: {v:.3f}" for w, v in zip(r.omega, r.rho_Tf)))
    if args.out:
        res.plot(f"{args.out}/frequency_response.png")
    return res


if __name__ == "__main__":
    main()
