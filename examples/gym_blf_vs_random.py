"""A BLF controller and a random policy evaluated through the same Gymnasium environment.

``N`` vehicles fly the first seconds of a mission (default the pipe) as one
:mod:`gymnasium.vector` environment (:func:`blfquad.envs.make_vector_env`), each from the mission's
start plus a seeded offset of up to ``--spread`` m per axis.  Two policies read the same
observation (measurement, reference) and command the same wrench action: ``blf-nominal`` (the
BLF of thesis ch. 3 without its robust input, ρ = 0: its surfaces and barriers on the mission's
nominal model; any registry name with ``--controller``), one controller per vehicle fed through
:meth:`~blfquad.controllers.base.Controller.update`, and a uniform random policy over the action
space.

Prints, per policy: the mean episode return (tracking reward; at most the duration in s), the
mean episode cost (Safety-Gymnasium ``info["cost"]``: position-bound excess + obstacle contacts,
summed over steps), the share of control steps with a cost, and the crash rate (episodes that
terminated: ground, world box or state envelope), over the ``N`` vehicles.

Usage: ``python examples/gym_blf_vs_random.py [--mission pipe] [--vehicles 8] [--duration 5]
[--controller blf-nominal] [--seed 0]`` (needs the extra: ``pip install 'blfquad[gym]'``).
"""

from __future__ import annotations

import argparse
import copy
import textwrap
import time

import numpy as np

from blfquad import layout as L
from blfquad.controllers.registry import DESCRIPTIONS
from blfquad.envs import make_vector_env
from blfquad.studies import build_controller, load_mission


def evaluate(venv, policy, seed: int) -> dict:
    """One episode per vehicle of ``venv`` under ``policy(obs, t) -> actions``."""
    n = venv.num_envs
    obs, info = venv.reset(seed=seed)
    t = np.asarray(info["t"], float)
    ret, cost, steps, cost_steps = np.zeros(n), np.zeros(n), np.zeros(n), np.zeros(n)
    alive = np.ones(n, bool)
    crashed = np.zeros(n, bool)
    while alive.any():
        obs, reward, terminated, truncated, info = venv.step(policy(obs, t, alive))
        t = np.asarray(info["t"], float)
        c = np.asarray(info["cost"], float)
        ret += np.where(alive, reward, 0.0)
        cost += np.where(alive, c, 0.0)
        cost_steps += alive & (c > 0.0)
        steps += alive
        crashed |= alive & terminated
        alive &= ~(terminated | truncated)  # the vector env auto-resets ended vehicles: ignore
    return dict(ret=ret, cost=cost, cost_share=cost_steps / steps, crashed=crashed)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--mission", default="pipe")
    ap.add_argument("--vehicles", type=int, default=8)
    ap.add_argument("--duration", type=float, default=5.0, help="episode length, s")
    ap.add_argument("--controller", default="blf-nominal",
                    help="the BLF controller (registry name)")
    ap.add_argument("--spread", type=float, default=0.05, help="start offset per axis, m")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()

    mission = load_mission(args.mission)
    # the BLF law commands the wrench in SI units: the physical action box, not [-1, 1]
    venv = make_vector_env(mission, args.vehicles, duration=args.duration,
                           start_spread=args.spread, normalize_actions=False)
    base = build_controller(mission, args.controller)
    ctrls = [copy.deepcopy(base) for _ in range(args.vehicles)]

    def blf(obs, t, alive):
        out = np.zeros((len(ctrls), L.QU_N))
        for i, c in enumerate(ctrls):
            if alive[i]:
                # beyond its bound the episode's cost books it: the law computes on
                out[i] = c.update(t[i], obs[i, :L.QY_N], obs[i, L.QY_N:],
                                  outside_bounds="compute").values
        return out

    venv.action_space.seed(args.seed)

    def random(obs, t, alive):
        return venv.action_space.sample()

    print(f"{args.mission}: {args.vehicles} vehicles, {args.duration:g} s episodes "
          f"({mission.rates()['control_rate']} Hz control), start offsets up to "
          f"{args.spread:g} m, wrench action")
    print(textwrap.fill(f"{args.controller}: "
                        f"{DESCRIPTIONS.get(args.controller, 'a registry controller')}", 80,
                        subsequent_indent="  "))
    print(f"{'policy':<12}{'return':>10}{'(max)':>8}{'cost':>12}{'cost steps':>12}"
          f"{'crash rate':>12}{'wall s':>8}")
    for name, policy in ((args.controller, blf), ("random", random)):
        for c in ctrls:
            c.reset()
        t0 = time.perf_counter()
        r = evaluate(venv, policy, args.seed)
        wall = time.perf_counter() - t0
        print(f"{name:<12}{r['ret'].mean():>10.3f}{args.duration:>8.1f}{r['cost'].mean():>12.3f}"
              f"{r['cost_share'].mean():>11.1%} {r['crashed'].mean():>11.0%}{wall:>8.1f}")
    venv.close()


if __name__ == "__main__":
    main()
