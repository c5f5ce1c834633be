"""RL optimisers that take a reward function, not just the env reward: SAC, TD3 (off-policy) and PPO, the
run bookkeeping they share (``run``), and the SAC experts (``expert``)."""

from dacairl.learners.offpolicy import train_off_policy
from dacairl.learners.ppo import PPO, PPOConfig, train_ppo
from dacairl.learners.run import RunConfig, TrainResult
from dacairl.learners.sac import SAC, SACConfig
from dacairl.learners.td3 import TD3, TD3Config

__all__ = ["RunConfig", "TrainResult", "train_off_policy", "SAC", "SACConfig", "TD3", "TD3Config", "PPO",
           "PPOConfig", "train_ppo"]
