"""dacairl: DAC-Augmented AIRL, a teaching library for adversarial imitation learning."""

from dacairl.envs import SUPPORTED_ENVS, make_env
from dacairl.policy import Policy, load_policy

__version__ = "0.1.0"
__all__ = ["SUPPORTED_ENVS", "make_env", "Policy", "load_policy", "__version__"]
