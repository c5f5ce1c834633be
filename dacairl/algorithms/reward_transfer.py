"""Reward transfer: a fresh policy trained in a new domain on a learned reward, not on the env's.

AIRL's claim (Fu et al., 2018) is that its state-only reward g transfers: a *new* policy trained on g under
changed dynamics does well there. The paper evaluates only the policy trained on normal terrain; this module
tests the claim itself. The same learner (PPO) with the same budget trains on hardcore terrain on one of

| source | reward of a step (s, a, s') | a true termination also earns |
|---|---|---|
| ``airl`` | g(s), AIRL's exported reward file (``reward_g.pt``) | ``gamma g(s_a) / (1 - gamma)`` |
| ``dac``  | ``log D(s, a) - log(1 - D(s, a))``, a DAC run folder's discriminator | ``gamma r(s_a, 0) / (1 - gamma)`` |
| ``env``  | the environment's own reward (the ceiling) | nothing |

and is evaluated with the environment's true return on the paper's hardcore seeds. Pseudocode::

    for each rollout of pi in the target domain:
        r_t = reward(s_t, clip(a_t)) + terminated_t * gamma r(s_a) / (1 - gamma)
        PPO update on r

PPO does not bootstrap at a termination, so the absorbing state's discounted future is added where a step
terminates: both learned rewards were trained with absorbing states, and without that term ending the
episode would be worth nothing, which is not what either discriminator learned.
"""

from __future__ import annotations

import os
from dataclasses import asdict
from pathlib import Path
from typing import Any, Callable

import numpy as np
import torch

from dacairl.algorithms.airl_reward import AIRLReward, load_reward
from dacairl.algorithms.augment import DISC_FORMAT, DACScore, load_dac_score
from dacairl.envs import env_info, make_env
from dacairl.io import safe_torch_load
from dacairl.learners.ppo import PPO, PPOConfig, Rollout, train_ppo
from dacairl.learners.run import RunConfig, TrainResult, seed_everything

#: Where the reward a transfer run trains on comes from.
SOURCES: tuple[str, ...] = ("airl", "dac", "env")


class DACReward:
    """DAC's discriminator as a reward of raw transitions, with the absorbing state's value.

    ``reward(obs, actions, terminated=flags, gamma=g)`` is the logit of D at ``(s, a)`` (indicator 0),
    plus ``g * r(s_a, 0) / (1 - g)`` where a flag is 1.
    """

    def __init__(self, score: DACScore):
        self.score, self.env_id = score, score.env_id
        info = env_info(self.env_id)
        self.obs_dim, self.act_dim = info.obs_dim, info.act_dim

    @property
    def absorbing_reward(self) -> float:
        """The logit of D at the absorbing state s_a = [0..0, 1] with the zero action."""
        x = torch.cat([torch.zeros(1, self.obs_dim), torch.ones(1, 1), torch.zeros(1, self.act_dim)], dim=-1)
        with torch.no_grad():
            return float(self.score.disc.score(x)[0])

    def __call__(self, obs: np.ndarray, actions: np.ndarray, *, terminated: np.ndarray | None = None,
                 gamma: float = 0.99) -> np.ndarray:
        r = self.score(obs, actions)
        if terminated is None:
            return r
        return r + np.asarray(terminated, dtype=np.float32) * np.float32(gamma * self.absorbing_reward / (1 - gamma))


Reward = AIRLReward | DACReward


def load_transfer_reward(path: str | os.PathLike, env_id: str) -> Reward:
    """The learned reward at ``path`` for ``env_id``: an AIRL reward file, a DAC run folder, or a DAC
    discriminator file (``augment.save_dac_discriminator``).

    A reward learned on another environment is refused (``ValueError``); a missing path raises
    ``FileNotFoundError``."""
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"{path} does not exist: give an AIRL reward file (reward_g.pt) or a DAC run "
                                "folder (with config.json and checkpoint.pt)")
    if path.is_dir() or _header(path) == DISC_FORMAT:
        reward = DACReward(load_dac_score(path))
        if reward.env_id != env_id:
            raise ValueError(f"{path} is a DAC discriminator learned on {reward.env_id!r}, not on {env_id!r}")
        return reward
    return load_reward(path, env_id=env_id)


def _header(path: Path) -> str | None:
    """The ``format`` header of a dacairl torch file (None where it has none)."""
    payload = safe_torch_load(path)
    return payload.get("format") if isinstance(payload, dict) else None


def source_of(reward: Reward | None) -> str:
    """'airl', 'dac' or 'env' (no learned reward)."""
    if reward is None:
        return "env"
    return "airl" if isinstance(reward, AIRLReward) else "dac"


def rollout_reward_fn(reward: Reward, low: np.ndarray, high: np.ndarray,
                      gamma: float) -> Callable[[Rollout], torch.Tensor]:
    """PPO's ``reward_fn``: a rollout's ``(T, N)`` rewards from ``reward``, actions clipped to the env's box
    (the actions the env received; the expert's, which the discriminators saw, lie inside it)."""
    low32, high32 = np.asarray(low, dtype=np.float32), np.asarray(high, dtype=np.float32)

    def reward_fn(rollout: Rollout) -> torch.Tensor:
        shape = rollout.terminated.shape
        obs = rollout.obs.reshape(-1, rollout.obs.shape[-1]).numpy()
        actions = np.clip(rollout.actions.reshape(-1, rollout.actions.shape[-1]).numpy(), low32, high32)
        terminated = rollout.terminated.reshape(-1).numpy()
        if isinstance(reward, AIRLReward):
            r = reward(obs, None if reward.state_only else actions, terminated=terminated, gamma=gamma)
        else:
            r = reward(obs, actions, terminated=terminated, gamma=gamma)
        return torch.as_tensor(np.asarray(r, dtype=np.float32)).reshape(shape)

    return reward_fn


def train_on_reward(reward: Reward | None, run: RunConfig, ppo: PPOConfig | None = None, *,
                    run_dir: str | os.PathLike | None = None, resume: bool = False, progress: bool = True,
                    callback: Callable[[int, dict[str, Any]], None] | None = None,
                    reward_path: str | None = None) -> TrainResult:
    """Train a fresh PPO policy on ``run`` (e.g. ``hardcore=True``) with ``reward`` (None: the env's reward).

    | argument    | meaning |
    |---|---|
    | reward      | ``load_transfer_reward(...)``, or None for the environment's reward |
    | run         | ``RunConfig``; evaluations use the true return (``eval_hardcore`` for the paper's seeds) |
    | ppo         | ``PPOConfig`` (default: this project's PPO defaults, as AIRL uses) |
    | reward_path | where the reward came from, written to config.json |
    """
    if reward is not None and reward.env_id != run.env_id:
        raise ValueError(f"the reward was learned on {reward.env_id!r}; this run trains on {run.env_id!r}")
    cfg = ppo or PPOConfig()
    info = env_info(run.env_id)
    env = make_env(run.env_id)
    low, high = env.action_space.low, env.action_space.high
    env.close()
    seed_everything(run.seed)
    reward_fn = None if reward is None else rollout_reward_fn(reward, low, high, cfg.gamma)
    agent = PPO(info.obs_dim, info.act_dim, low, high, cfg, reward_fn=reward_fn)
    record = {"transfer": {"source": source_of(reward), "reward_path": reward_path,
                           "absorbing_reward": None if reward is None else reward.absorbing_reward},
              "ppo": asdict(cfg)}
    return train_ppo(agent, run, run_dir=run_dir, resume=resume, progress=progress, callback=callback,
                     algo="transfer", config_record=record)
