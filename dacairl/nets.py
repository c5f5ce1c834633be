"""Networks: MLPs, a tanh-squashed Gaussian actor, a deterministic actor, and twin critics.

The twin critics are one *ensemble* module: both Q-networks' weights are stacked and evaluated with
batched matrix products, so two critics cost one forward pass of Python overhead. On a laptop CPU
with 256x256 networks, that overhead (not the arithmetic) is what limits steps per second.
"""

from __future__ import annotations

import math
from typing import Sequence

import torch
from torch import nn
from torch.nn import functional as F

LOG_STD_MIN, LOG_STD_MAX = -5.0, 2.0


def mlp(in_dim: int, out_dim: int, hidden: Sequence[int], activation: type[nn.Module] = nn.ReLU) -> nn.Sequential:
    """A plain MLP ``in_dim -> hidden... -> out_dim`` with ``activation`` between layers."""
    layers: list[nn.Module] = []
    dims = [in_dim, *hidden]
    for a, b in zip(dims[:-1], dims[1:]):
        layers += [nn.Linear(a, b), activation()]
    layers.append(nn.Linear(dims[-1], out_dim))
    return nn.Sequential(*layers)


class EnsembleLinear(nn.Module):
    """``n`` independent linear layers applied in one batched product: ``(n, B, in) -> (n, B, out)``."""

    def __init__(self, n: int, in_dim: int, out_dim: int):
        super().__init__()
        self.weight = nn.Parameter(torch.empty(n, in_dim, out_dim))
        self.bias = nn.Parameter(torch.empty(n, 1, out_dim))
        bound = 1.0 / math.sqrt(in_dim)  # nn.Linear's default initialisation, per member
        nn.init.uniform_(self.weight, -bound, bound)
        nn.init.uniform_(self.bias, -bound, bound)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if x.dim() == 2:  # the same input for every member
            return torch.matmul(x, self.weight) + self.bias
        return torch.baddbmm(self.bias, x, self.weight)


class TwinQ(nn.Module):
    """Two Q-networks ``Q_i(s, a)`` evaluated together; ``forward`` returns shape ``(2, B)``."""

    def __init__(self, obs_dim: int, act_dim: int, hidden: Sequence[int] = (256, 256), n: int = 2):
        super().__init__()
        dims = [obs_dim + act_dim, *hidden]
        self.layers = nn.ModuleList(EnsembleLinear(n, a, b) for a, b in zip(dims[:-1], dims[1:]))
        self.out = EnsembleLinear(n, dims[-1], 1)

    def forward(self, obs: torch.Tensor, act: torch.Tensor) -> torch.Tensor:
        x = torch.cat([obs, act], dim=-1)
        # One (B, in) input seen by every member: an expanded view (no copy) feeds baddbmm directly,
        # faster than broadcasting inside matmul (docs/findings/cpu-speed.md).
        x = x.unsqueeze(0).expand(self.out.weight.shape[0], *x.shape)
        for layer in self.layers:
            x = F.relu(layer(x))
        return self.out(x).squeeze(-1)

    def first(self, obs: torch.Tensor, act: torch.Tensor) -> torch.Tensor:
        """``Q_1(s, a)`` alone, shape ``(B,)``: equal to ``forward(obs, act)[0]`` at half the cost."""
        x = torch.cat([obs, act], dim=-1)
        for layer in self.layers:
            x = F.relu(torch.addmm(layer.bias[0], x, layer.weight[0]))
        return torch.addmm(self.out.bias[0], x, self.out.weight[0]).squeeze(-1)


class ActionScaler(nn.Module):
    """Maps ``[-1, 1]`` to the env's box ``[low, high]`` and back (buffers, so they are saved)."""

    def __init__(self, low: Sequence[float], high: Sequence[float]):
        super().__init__()
        low_t = torch.as_tensor(low, dtype=torch.float32)
        high_t = torch.as_tensor(high, dtype=torch.float32)
        self.register_buffer("scale", (high_t - low_t) / 2.0)
        self.register_buffer("bias", (high_t + low_t) / 2.0)

    def to_env(self, u: torch.Tensor) -> torch.Tensor:
        return u * self.scale + self.bias

    def to_unit(self, a: torch.Tensor) -> torch.Tensor:
        return (a - self.bias) / self.scale


class SquashedGaussianActor(nn.Module):
    """pi(a|s): ``a = scale * tanh(u) + bias`` with ``u ~ N(mu(s), sigma(s))``.

    ``forward`` samples (reparameterised) and returns ``(action, log_prob)``; ``log_prob(obs, action)``
    scores a given env action, which off-policy AIRL needs for its logit ``f - log pi(a|s)``.
    """

    def __init__(self, obs_dim: int, act_dim: int, low, high, hidden: Sequence[int] = (256, 256)):
        super().__init__()
        self.trunk = mlp(obs_dim, 2 * act_dim, hidden)
        self.scaler = ActionScaler(low, high)
        self.act_dim = act_dim

    def _dist(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        mu, log_std = self.trunk(obs).chunk(2, dim=-1)
        log_std = torch.clamp(log_std, LOG_STD_MIN, LOG_STD_MAX)
        return mu, log_std

    def forward(
        self, obs: torch.Tensor, deterministic: bool = False, with_log_prob: bool = True
    ) -> tuple[torch.Tensor, torch.Tensor | None]:
        mu, log_std = self._dist(obs)
        std = log_std.exp()
        u = mu if deterministic else mu + std * torch.randn_like(mu)
        action = self.scaler.to_env(torch.tanh(u))
        if not with_log_prob:
            return action, None
        return action, self._log_prob_u(u, mu, log_std)

    def _log_prob_u(self, u: torch.Tensor, mu: torch.Tensor, log_std: torch.Tensor) -> torch.Tensor:
        # Gaussian log-density of u, minus log|det d a / d u| of the squashing. The tanh term uses the
        # numerically stable identity log(1 - tanh(u)^2) = 2 (log 2 - u - softplus(-2u)).
        z = (u - mu) / log_std.exp()
        gauss = (-0.5 * z.pow(2) - log_std - 0.5 * math.log(2 * math.pi)).sum(-1)
        squash = (2.0 * (math.log(2.0) - u - F.softplus(-2.0 * u))).sum(-1)
        return gauss - squash - torch.log(self.scaler.scale).sum()

    def log_prob(self, obs: torch.Tensor, action: torch.Tensor, eps: float = 1e-6) -> torch.Tensor:
        """log pi(action | obs) for env-space actions (clipped just inside the box before atanh)."""
        mu, log_std = self._dist(obs)
        y = torch.clamp(self.scaler.to_unit(action), -1.0 + eps, 1.0 - eps)
        return self._log_prob_u(torch.atanh(y), mu, log_std)


class DeterministicActor(nn.Module):
    """mu(s) = scale * tanh(MLP(s)) + bias: TD3's actor."""

    def __init__(self, obs_dim: int, act_dim: int, low, high, hidden: Sequence[int] = (256, 256)):
        super().__init__()
        self.trunk = mlp(obs_dim, act_dim, hidden)
        self.scaler = ActionScaler(low, high)
        self.act_dim = act_dim

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return self.scaler.to_env(torch.tanh(self.trunk(obs)))


@torch.no_grad()
def polyak_update(target: nn.Module, source: nn.Module, tau: float) -> None:
    """``target <- (1 - tau) target + tau source`` for every parameter, in one fused call."""
    torch._foreach_lerp_(list(target.parameters()), list(source.parameters()), tau)


def orthogonal_init(net: nn.Sequential, out_gain: float) -> nn.Sequential:
    """PPO's initialisation (SB3, CleanRL): orthogonal weights, gain sqrt(2) on hidden layers and
    ``out_gain`` on the last one (0.01 for the policy mean, 1 for the value), zero biases."""
    linears = [m for m in net if isinstance(m, nn.Linear)]
    for i, layer in enumerate(linears):
        nn.init.orthogonal_(layer.weight, gain=out_gain if i == len(linears) - 1 else math.sqrt(2.0))
        nn.init.zeros_(layer.bias)
    return net


class DiagGaussianActor(nn.Module):
    """pi(a|s) = N(mu(s), diag(sigma^2)) with a state-independent ``log_std``: PPO's actor.

    The one thing easy to get wrong: actions are **not squashed**. The sample ``a`` is what the
    learner stores and scores; the env receives ``clip(a, low, high)``. Scoring the unclipped sample
    keeps ``log pi`` an exact Gaussian density, which PPO's ratio and AIRL's logit ``f - log pi(a|s)``
    both need -- also for expert actions near the bounds, where a tanh-squashed density explodes.
    """

    def __init__(self, obs_dim: int, act_dim: int, low, high, hidden: Sequence[int] = (64, 64)):
        super().__init__()
        self.mean_net = orthogonal_init(mlp(obs_dim, act_dim, hidden, nn.Tanh), out_gain=0.01)
        self.log_std = nn.Parameter(torch.zeros(act_dim))
        # Not saved in the state dict: the policy file stores the box separately.
        self.register_buffer("low", torch.as_tensor(low, dtype=torch.float32), persistent=False)
        self.register_buffer("high", torch.as_tensor(high, dtype=torch.float32), persistent=False)
        self.act_dim = act_dim

    def forward(self, obs: torch.Tensor) -> torch.distributions.Normal:
        """The action distribution at ``obs`` (per dimension; sum ``log_prob`` over the last axis)."""
        return torch.distributions.Normal(self.mean_net(obs), self.log_std.exp(), validate_args=False)

    def _log_prob(self, mean: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        z = (actions - mean) * torch.exp(-self.log_std)
        return (-0.5 * z.pow(2) - self.log_std - 0.5 * math.log(2 * math.pi)).sum(-1)

    def log_prob(self, obs: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """log pi(actions | obs) of unclipped actions, summed over action dimensions: shape ``(B,)``."""
        return self._log_prob(self.mean_net(obs), actions)

    def sample(self, obs: torch.Tensor,
               generator: torch.Generator | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        """An unclipped sample ``a ~ pi(.|obs)`` and its ``log pi(a|obs)``."""
        mean = self.mean_net(obs)
        actions = mean + self.log_std.exp() * torch.randn(mean.shape, generator=generator)
        return actions, self._log_prob(mean, actions)

    def entropy(self) -> torch.Tensor:
        """Entropy of pi(.|s), the same for every state (the std does not depend on it): a scalar."""
        return (self.log_std + 0.5 * math.log(2 * math.pi * math.e)).sum()

    def clip(self, actions: torch.Tensor) -> torch.Tensor:
        """What the env receives: ``actions`` clipped to the box ``[low, high]``."""
        return torch.clamp(actions, self.low, self.high)
