#!/usr/bin/env python
"""What ending an episode is worth under the reward that AIRL-PPO runs learned, beside what living is worth.

With absorbing states (``AIRLConfig.absorbing``) a termination leads to s_a, and PPO's reward at a termination
gains the absorbing state's discounted future ``gamma r(s_a) / (1 - gamma)``, where
``r(s_a) = g(s_a) + (gamma - 1) h(s_a)`` (``dacairl.algorithms.airl.AIRL.absorbing_reward``). A policy whose
own steps earn less than ``r(s_a)`` each is paid to fall. For each published AIRL-PPO run of an experiment on
one environment whose reward file holds the potential h (version 2), this prints ``r(s_a)``, the mean learned
``f(s, a, s') = g(s) + gamma h(s') - h(s)`` on the expert's transitions, and the mean ``f`` along episodes of
the run's final policy (deterministic actions, the next state s_a where an episode terminates), with their
lengths. The numbers in docs/findings/airl-tuning.md (Hopper-v5) come from

    python benchmarks/termination_value.py --experiment sanity --env Hopper-v5

A run trained on episodes that go on after a fall (``fixed_horizon``, the airl-horizon experiment) is rolled out
the way it trained, to the time limit, and its mean ``f`` is also split into the steps before its first fall
and those after it: whether, by the learned reward, lying fallen is worse than what the policy does upright.
Those numbers, in docs/findings/airl-fixed-horizon.md, come from

    python benchmarks/termination_value.py --experiment airl-horizon --env Hopper-v5

It collects the expert data as the runs' sweep did (the shipped expert, data seed 0, the runs' expert size; a
minute on one core) unless ``--expert FILE`` names that file (a sweep's ``data/<env>-<size>-seed0.npz``).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import torch

from dacairl.algorithms.airl_reward import load_reward
from dacairl.data import collect_expert_dataset, load_dataset
from dacairl.envs import make_env
from dacairl.lab.compat import record_rules
from dacairl.lab.results import RESULTS_DIR, load_results
from dacairl.policy import load_policy


def absorbing_potential(reward) -> float:
    """h(s_a), the potential of the indicator state ``[0..0, 1]`` of the discriminator's inputs."""
    s_a = torch.cat([torch.zeros(1, reward.obs_dim), torch.ones(1, 1)], dim=-1)
    with torch.no_grad():
        return float(reward.h(s_a)[0])


def learned_f(reward, obs: np.ndarray, next_obs: np.ndarray, terminated: np.ndarray) -> np.ndarray:
    """``f = g(s) + gamma h(s') - h(s)`` per transition, with s' = s_a where it terminated."""
    h_next = np.where(terminated > 0, absorbing_potential(reward), reward.potential(next_obs))
    return reward(obs) + reward.gamma * h_next - reward.potential(obs)


def absorbing_value(reward) -> float:
    """``r(s_a) = g(s_a) + (gamma - 1) h(s_a)``: one step in the absorbing state, as AIRL trained with it."""
    return reward.absorbing_reward + (reward.gamma - 1.0) * absorbing_potential(reward)


def own_episodes(reward, policy_path: Path, env_id: str, episodes: int,
                 fixed_horizon: bool = False) -> tuple[float, list[int], float | None, float | None, list[int | None]]:
    """Over ``episodes`` deterministic episodes of the policy (seeds 30,000,000 + i): the mean ``f``, the episode
    lengths, the mean ``f`` before and after the first fall, and the step of that fall (None: it never fell). With
    ``fixed_horizon`` the episodes go on after a fall (``make_env(fixed_horizon=True)``), as such runs trained;
    without it a fall ends the episode, so nothing comes after it (None)."""
    policy, env = load_policy(policy_path), make_env(env_id, fixed_horizon=fixed_horizon)
    rows, lengths, falls = [], [], []
    for i in range(episodes):
        obs, _ = env.reset(seed=30_000_000 + i)
        done, n, fell_at = False, 0, None
        while not done:
            next_obs, _, terminated, truncated, _ = env.step(policy.act(obs, deterministic=True))
            n += 1
            if fell_at is None and (terminated or not env.unwrapped.is_healthy):
                fell_at = n
            rows.append((obs, next_obs, float(terminated), fell_at is not None and n > fell_at))
            obs, done = next_obs, terminated or truncated
        lengths.append(n)
        falls.append(fell_at)
    obs, next_obs, terminated, fallen = (np.array(c) for c in zip(*rows))
    f = learned_f(reward, obs, next_obs, terminated)
    after = float(f[fallen].mean()) if fallen.any() else None
    return float(f.mean()), lengths, float(f[~fallen].mean()), after, falls


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--experiment", default="sanity")
    parser.add_argument("--size", default="paper")
    parser.add_argument("--env", default="Hopper-v5")
    parser.add_argument("--expert", type=Path, default=None, help="the runs' expert data (.npz); default: collect")
    parser.add_argument("--episodes", type=int, default=3, help="episodes of each run's final policy")
    args = parser.parse_args()
    torch.set_num_threads(1)
    records = [r for r in load_results(args.experiment, args.size, complete_only=True)
               if r["env_id"] == args.env and (r["algo"], r["learner"]) == ("airl", "ppo")]
    if not records:
        raise SystemExit(f"no finished AIRL-PPO run of {args.experiment} ({args.size}) on {args.env} is published")
    size = records[0]["expert_size"]
    data = (load_dataset(args.expert, env_id=args.env) if args.expert is not None
            else collect_expert_dataset(args.env, size, seed=0))
    print(f"expert data: {len(data.obs)} transitions, {int(data.terminated.sum())} of them terminations\n")
    print("| run | entropy weight | training episodes | final return | r(s_a) | mean f, expert | mean f, own policy | "
          "own episode lengths | own first falls | mean f before the fall | mean f after it |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    policies = Path(RESULTS_DIR) / "policies"
    for r in sorted(records, key=lambda r: (dict(record_rules(r))["entropy_weight"], r["seed"])):
        weight = dict(record_rules(r))["entropy_weight"]
        fixed = bool((r.get("algorithm") or {}).get("fixed_horizon", False))
        start = f"| seed {r['seed']} | {weight:g} | {'go on after a fall' if fixed else 'end at a fall'} | " \
                f"{r['final_eval']['mean']:.1f} |"
        reward = load_reward(policies / f"{r['run_id']}.reward_g.pt")
        if reward.h is None or not reward.absorbing or not reward.state_only:
            why = f"a reward file of version {reward.version}: no h" if reward.h is None else "not g(s) with s_a"
            print(f"{start} ({why}) | | | | | | |")
            continue
        r_sa = absorbing_value(reward)
        f_expert = learned_f(reward, data.obs, data.next_obs, data.terminated).mean()
        f_own, lengths, before, after, falls = own_episodes(reward, policies / f"{r['run_id']}.pt", args.env,
                                                            args.episodes, fixed_horizon=fixed)
        print(f"{start} {r_sa:.2f} | {f_expert:.2f} | {f_own:.2f} | {', '.join(map(str, lengths))} | "
              f"{', '.join('-' if n is None else str(n) for n in falls)} | {before:.2f} | "
              f"{'-' if after is None else f'{after:.2f}'} |")


if __name__ == "__main__":
    main()
