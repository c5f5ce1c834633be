"""Discriminators of adversarial imitation: DAC's D(s, a) and AIRL's D(s, a, s'), one interface.

Every discriminator here outputs an *expert-is-high logit* ``l``: ``D = sigmoid(l)`` is the
probability that a transition came from the expert. Training is logistic regression, expert label
1 and policy label 0, each BCE a mean over its half of the batch::

    loss = bce_weight * [ BCE(l(expert), 1) + BCE(l(policy), 0) ] + regulariser

and the reward the learner trains on is ``log D - log(1 - D)``, which is *exactly the logit* (since
``log sigmoid(l) - log(1 - sigmoid(l)) = l``). So ``reward(batch)`` is ``logits(batch)`` without a
graph, except where AIRL's reward conventions say otherwise (see ``AIRLDiscriminator.reward``).

| class                 | logit                         | bce_weight | regulariser |
|---|---|---|---|
| ``DACDiscriminator``  | ``MLP([s, a])``               | 1: the sum (``dac``)     | gradient penalty, lambda = 10 |
| ``AIRLDiscriminator`` | ``f(s, a, s') - log pi(a|s)`` | 0.5: the mean (``imitation``) | optional gradient penalty |

with AIRL's ``f(s, a, s') = g(s) + gamma (1 - terminated) h(s') - h(s)``; ``dac`` is google-research's.
See docs/findings/dac-loss-weighting.md.

Absorbing states: the discriminators are agnostic. Callers pass transitions already wrapped
(``dacairl.data.to_absorbing``, or AIRL's ``prepare``): ``obs_dim`` *includes* the indicator feature, the
absorbing state is just another input, and ``terminated`` is 0 everywhere.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any, NamedTuple

import torch
from torch import nn
from torch.nn import functional as F

from dacairl.nets import mlp

ACTIVATIONS: dict[str, type[nn.Module]] = {"tanh": nn.Tanh, "relu": nn.ReLU}


class DiscBatch(NamedTuple):
    """A minibatch the discriminator scores (float32 tensors, leading dimension = batch)."""

    obs: torch.Tensor
    actions: torch.Tensor
    next_obs: torch.Tensor
    #: 1.0 where the transition ended in a *true* termination (h(s') is dropped), else 0.0.
    terminated: torch.Tensor
    #: log pi(a|s) of the *current* policy at these (s, a), for expert and policy batches alike
    #: (AIRL needs it; DAC ignores it).
    log_prob: torch.Tensor | None = None
    #: 1.0 on an absorbing state's self-loop row (s_a, 0, s_a) that AIRL adds after a termination
    #: (``dacairl.algorithms.airl``, absorbing=True); None: no such rows.
    absorbing: torch.Tensor | None = None

    @classmethod
    def from_batch(cls, batch: Any, log_prob: torch.Tensor | None = None) -> DiscBatch:
        """From anything with ``obs, actions, next_obs, terminated`` (e.g. a replay ``Batch``)."""
        return cls(batch.obs, batch.actions, batch.next_obs, batch.terminated, log_prob)


def unit_norm_penalty(grad: torch.Tensor) -> torch.Tensor:
    """``mean_b (||grad_b||_2 - 1)^2``: the penalty on per-row input gradients."""
    return (grad.norm(2, dim=-1) - 1.0).pow(2).mean()


def interpolate(x_expert: torch.Tensor, x_policy: torch.Tensor, eps: torch.Tensor) -> torch.Tensor:
    """``eps x_expert + (1 - eps) x_policy`` with one weight per row (``eps`` of shape ``(B,)``)."""
    if x_expert.shape != x_policy.shape:
        raise ValueError(f"the gradient penalty pairs expert and policy samples; got shapes "
                         f"{tuple(x_expert.shape)} and {tuple(x_policy.shape)}")
    w = eps.unsqueeze(-1)
    return w * x_expert + (1.0 - w) * x_policy


def mlp_input_gradient(net: nn.Sequential, x: torch.Tensor) -> torch.Tensor:
    """``d net(x) / d x`` per row, for a scalar-output MLP of ``nn.Linear`` and tanh/ReLU layers.

    The chain rule written out, ``W_1^T (act'(z_1) * W_2^T (act'(z_2) * ... w_out))``, as ordinary
    differentiable tensor operations: the gradient penalty then needs one backward pass, not
    autograd's double backward, which builds a second graph. Equal to
    ``torch.autograd.grad(net(x).sum(), x, create_graph=True)`` (tested), including its derivative with
    respect to the weights. See docs/findings/cpu-speed.md.
    """
    modules = list(net)
    linears = [m for m in modules if isinstance(m, nn.Linear)]
    if linears[-1].out_features != 1 or len(modules) != 2 * len(linears) - 1:
        raise ValueError("mlp_input_gradient needs Linear, activation, ..., Linear with one output")
    derivatives = []  # act'(z_k) of each hidden layer, from its output h_k = act(z_k)
    h = x
    for linear, act in zip(modules[0::2], modules[1::2]):
        h = act(linear(h))
        if isinstance(act, nn.Tanh):
            derivatives.append(1.0 - h * h)
        elif isinstance(act, nn.ReLU):
            derivatives.append((h > 0).to(h.dtype))
        else:
            raise ValueError(f"mlp_input_gradient supports tanh and ReLU, not {type(act).__name__}")
    delta = linears[-1].weight  # (1, H): d out / d h_L, the same for every row
    for linear, derivative in zip(reversed(linears[:-1]), reversed(derivatives)):
        delta = (delta * derivative) @ linear.weight
    return delta.expand(x.shape[0], -1) if delta.shape[0] != x.shape[0] else delta


class Discriminator(nn.Module):
    """Base class: subclasses define ``logits`` and may add a ``regulariser``.

    Subclasses set ``self.optimizer`` (Adam over their parameters) at the end of ``__init__``; then
    ``train_step(expert, policy)`` does one gradient step, and ``training_state()`` /
    ``load_training_state()`` checkpoint the weights together with the optimiser.
    """

    optimizer: torch.optim.Optimizer
    #: Weight of each half's BCE mean in ``loss``; 0.5 is the BCE of the concatenated expert and policy
    #: batch (equal halves), as ``imitation`` trains AIRL (``adversarial/common.py``, ``train_disc``).
    bce_weight: float = 0.5

    def logits(self, batch: DiscBatch) -> torch.Tensor:
        """Expert-is-high logit, shape ``(B,)``."""
        raise NotImplementedError

    def regulariser(self, expert: DiscBatch, policy: DiscBatch,
                    generator: torch.Generator | None = None) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        """Extra loss term (default: none)."""
        return torch.zeros(()), {}

    def loss(self, expert: DiscBatch, policy: DiscBatch,
             generator: torch.Generator | None = None) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        """``bce_weight * (BCE(expert, 1) + BCE(policy, 0))`` + regulariser, each BCE a mean over its half.

        ``generator`` drives any randomness of the regulariser (the interpolation weights of the
        gradient penalty); ``None`` uses the global torch RNG.
        """
        logit_e, logit_p = self.logits(expert), self.logits(policy)
        bce = self.bce_weight * (F.binary_cross_entropy_with_logits(logit_e, torch.ones_like(logit_e))
                                 + F.binary_cross_entropy_with_logits(logit_p, torch.zeros_like(logit_p)))
        reg, info = self.regulariser(expert, policy, generator)
        loss = bce + reg
        info.update({
            "disc/loss": loss.detach(),
            "disc/bce": bce.detach(),
            "disc/expert_acc": (logit_e > 0).float().mean().detach(),
            "disc/policy_acc": (logit_p < 0).float().mean().detach(),
            "disc/expert_logit": logit_e.detach().mean(),
            "disc/policy_logit": logit_p.detach().mean(),
        })
        return loss, info

    def train_step(self, expert: DiscBatch, policy: DiscBatch,
                   generator: torch.Generator | None = None) -> dict[str, torch.Tensor]:
        """One Adam step on ``loss(expert, policy)``; returns its detached metrics."""
        loss, info = self.loss(expert, policy, generator)
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        self.optimizer.step()
        return info

    @torch.no_grad()
    def reward(self, batch: DiscBatch) -> torch.Tensor:
        """The learner's reward ``log D - log(1 - D)``, which equals the logit (no graph)."""
        return self.logits(batch)

    def training_state(self) -> dict[str, Any]:
        """Weights and optimiser state, for checkpoints."""
        return {"model": self.state_dict(), "optimizer": self.optimizer.state_dict()}

    def load_training_state(self, state: dict[str, Any]) -> None:
        self.load_state_dict(state["model"])
        self.optimizer.load_state_dict(state["optimizer"])


def _activation(name: str) -> type[nn.Module]:
    if name not in ACTIVATIONS:
        raise ValueError(f"activation must be one of {sorted(ACTIVATIONS)}, got {name!r}")
    return ACTIVATIONS[name]


# ---------------------------------------------------------------------------------------------------
# DAC


@dataclass
class DACDiscriminatorConfig:
    """Hyperparameters of DAC's discriminator.

    The default network is 100x100 tanh with PyTorch's default initialisation; the reference
    (google-research ``dac``, ``gail.py``, ``Discriminator``) uses 256x256 tanh with orthogonal weights.
    Loss, learning rate and penalty are the reference's (``GAIL.update``: Adam at 1e-3, lambda 10).
    """

    hidden: tuple[int, ...] = (100, 100)
    """Hidden layer sizes of D(s, a) (the reference: 256, 256)."""
    activation: str = "tanh"
    """Hidden activation: 'tanh' (the DAC paper) or 'relu'."""
    lr: float = 1e-3
    """Adam learning rate."""
    grad_penalty: float = 10.0
    """Weight lambda of the gradient penalty on expert/policy interpolates (0 disables it)."""
    bce_weight: float = 1.0
    """Weight of each BCE mean: loss = bce_weight * (BCE_expert + BCE_policy) + grad_penalty * GP; 1 is the
    reference's sum (tfgan's ``modified_discriminator_loss``); 0.5, the mean of the two halves, is what this
    project's runs before used. See docs/findings/dac-loss-weighting.md."""


class DACDiscriminator(Discriminator):
    """D(s, a) = sigmoid(MLP([s, a])); the reward is the logit ``log D - log(1 - D)``.

    Loss: ``bce_weight * (BCE(expert, 1) + BCE(policy, 0)) + lambda * GP``. The gradient penalty
    (WGAN-GP style, Gulrajani et al. 2017, as DAC uses it) pushes the norm of ``d logit / d [s, a]``
    towards 1 on random interpolates of expert and policy pairs. It keeps D from becoming a step
    function whose reward is flat almost everywhere and huge at the boundary. Expert and policy
    minibatches must have the same size (they are paired for the interpolation).
    """

    def __init__(self, obs_dim: int, act_dim: int, config: DACDiscriminatorConfig | None = None):
        super().__init__()
        self.config = cfg = config or DACDiscriminatorConfig()
        if not cfg.bce_weight > 0:
            raise ValueError(f"bce_weight must be > 0, got {cfg.bce_weight}")
        self.bce_weight = float(cfg.bce_weight)
        self.obs_dim, self.act_dim = obs_dim, act_dim
        self.net = mlp(obs_dim + act_dim, 1, cfg.hidden, _activation(cfg.activation))
        self.optimizer = torch.optim.Adam(self.parameters(), lr=cfg.lr, fused=True)

    def score(self, x: torch.Tensor) -> torch.Tensor:
        """The logit of concatenated inputs ``x = [s, a]``, shape ``(B,)``."""
        return self.net(x).squeeze(-1)

    def logits(self, batch: DiscBatch) -> torch.Tensor:
        return self.score(torch.cat([batch.obs, batch.actions], dim=-1))

    def regulariser(self, expert: DiscBatch, policy: DiscBatch,
                    generator: torch.Generator | None = None) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        if self.config.grad_penalty == 0:
            return torch.zeros(()), {}
        x_e = torch.cat([expert.obs, expert.actions], dim=-1)
        x_p = torch.cat([policy.obs, policy.actions], dim=-1)
        eps = torch.rand(x_e.shape[0], generator=generator)
        grad = mlp_input_gradient(self.net, interpolate(x_e, x_p, eps))
        gp = unit_norm_penalty(grad)
        return self.config.grad_penalty * gp, {"disc/grad_penalty": gp.detach()}


# ---------------------------------------------------------------------------------------------------
# AIRL


@dataclass
class AIRLDiscriminatorConfig:
    """Hyperparameters of AIRL's discriminator (Fu et al., 2018)."""

    state_only: bool = True
    """Reward g(s) (disentangled: what transfers across dynamics) instead of g(s, a)."""
    reward_hidden: tuple[int, ...] = (256, 256)
    """Hidden layer sizes of the reward network g."""
    potential_hidden: tuple[int, ...] = (256, 256)
    """Hidden layer sizes of the shaping potential h."""
    activation: str = "relu"
    """Hidden activation of g and h: 'relu' or 'tanh'."""
    lr: float = 1e-3
    """Adam learning rate."""
    grad_penalty: float | None = None
    """Weight of a gradient penalty on f over (s, a, s') interpolates. 0: off, as in AIRL; None: the
    learner's default (``airl.AIRLConfig``, ``mixed.MixedConfig``): off with PPO, ``SAC_GRAD_PENALTY``
    with SAC, where without it D diverges (docs/findings/airl-on-sac.md); a discriminator built alone reads
    None as 0."""


#: The default gradient penalty of AIRL's discriminator with an off-policy SAC learner (DAC's lambda).
SAC_GRAD_PENALTY = 10.0


def with_default_penalty(config: AIRLDiscriminatorConfig, learner: str) -> AIRLDiscriminatorConfig:
    """``config`` with ``grad_penalty`` None resolved for ``learner``: 0 with 'ppo', ``SAC_GRAD_PENALTY`` with 'sac'."""
    if config.grad_penalty is not None:
        return config
    return replace(config, grad_penalty=SAC_GRAD_PENALTY if learner == "sac" else 0.0)


class AIRLDiscriminator(Discriminator):
    """D(s, a, s') = sigmoid(f(s, a, s') - log pi(a|s)) with ``f = g + gamma (1 - terminated) h(s') - h(s)``.

    This is ``D = exp(f) / (exp(f) + pi(a|s))``: at optimum f recovers the expert's advantage, g the
    reward (up to a constant) and h the value. ``log pi(a|s)`` is the *current* policy's log-density
    of the batch's actions, on the expert batch as on the policy batch, so ``DiscBatch.log_prob`` is
    required by ``logits`` and ``loss`` (the policy must be stochastic). A true termination drops
    ``h(s')`` (nothing follows it); a time-limit truncation has ``terminated = 0`` and keeps it.

    Reward convention (``reward``): ``log D - log(1 - D) = f - log pi``, for a learner without an
    entropy term of its own (this project's PPO default). With ``entropy_from_learner=True`` the
    reward is ``f`` alone and the learner's entropy term plays the role of ``-log pi`` (in expectation
    over ``a ~ pi``, ``-log pi(a|s)`` is the entropy ``H(pi(.|s))``): SAC's soft backup, which pays it at
    the policy's own actions (the SAC default), or PPO's bonus as in ``imitation``
    (per state and weighted by ``ent_coef``, so only approximately the same objective). The caller
    says which one it wants.
    """

    def __init__(self, obs_dim: int, act_dim: int, gamma: float,
                 config: AIRLDiscriminatorConfig | None = None):
        super().__init__()
        self.config = cfg = config or AIRLDiscriminatorConfig()
        self.obs_dim, self.act_dim, self.gamma = obs_dim, act_dim, gamma
        act = _activation(cfg.activation)
        self.g = mlp(obs_dim + (0 if cfg.state_only else act_dim), 1, cfg.reward_hidden, act)
        self.h = mlp(obs_dim, 1, cfg.potential_hidden, act)
        self.optimizer = torch.optim.Adam(self.parameters(), lr=cfg.lr, fused=True)

    def reward_test(self, obs: torch.Tensor, actions: torch.Tensor | None = None) -> torch.Tensor:
        """The disentangled reward g(s) (or g(s, a) when not ``state_only``), for reward transfer."""
        if self.config.state_only:
            return self.g(obs).squeeze(-1)
        if actions is None:
            raise ValueError("this AIRL discriminator has a state-action reward g(s, a): pass actions")
        return self.g(torch.cat([obs, actions], dim=-1)).squeeze(-1)

    def _f(self, obs: torch.Tensor, actions: torch.Tensor, next_obs: torch.Tensor,
           terminated: torch.Tensor) -> torch.Tensor:
        h = self.h(torch.cat([obs, next_obs], dim=0)).squeeze(-1)  # h(s) and h(s') in one pass
        h_s, h_next = h[: obs.shape[0]], h[obs.shape[0]:]
        return self.reward_test(obs, actions) + self.gamma * (1.0 - terminated) * h_next - h_s

    def f(self, batch: DiscBatch) -> torch.Tensor:
        """``f(s, a, s') = g + gamma (1 - terminated) h(s') - h(s)``, shape ``(B,)``."""
        return self._f(batch.obs, batch.actions, batch.next_obs, batch.terminated)

    def logits(self, batch: DiscBatch) -> torch.Tensor:
        """``f(s, a, s') - log pi(a|s)``."""
        if batch.log_prob is None:
            raise ValueError("AIRL's logit is f(s,a,s') - log pi(a|s): the batch needs log_prob, the current "
                             "policy's log-density of its actions (for expert and policy batches)")
        return self.f(batch) - batch.log_prob

    @torch.no_grad()
    def reward(self, batch: DiscBatch, entropy_from_learner: bool = False,
               entropy_weight: float = 1.0) -> torch.Tensor:
        """``f - w log pi`` (w = ``entropy_weight``; w = 1 is log D - log(1 - D)); ``f`` alone when the
        learner's entropy bonus supplies ``-log pi`` (PPO, as in ``imitation``). See the class docstring."""
        if entropy_from_learner:
            return self.f(batch)
        if entropy_weight == 1.0:
            return self.logits(batch)
        logit = self.logits(batch)  # f - log pi (checks that the batch carries log pi)
        return logit + (1.0 - entropy_weight) * batch.log_prob

    def regulariser(self, expert: DiscBatch, policy: DiscBatch,
                    generator: torch.Generator | None = None) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        """Optional gradient penalty of f with respect to ``[s, a, s']``.

        ``terminated`` is interpolated with the same weights but is not differentiated (it is a flag,
        not an input the discriminator should be smooth in); ``log pi`` does not depend on the
        discriminator and is left out.
        """
        if not self.config.grad_penalty:  # 0, or None outside a learner's config
            return torch.zeros(()), {}
        x_e = torch.cat([expert.obs, expert.actions, expert.next_obs], dim=-1)
        x_p = torch.cat([policy.obs, policy.actions, policy.next_obs], dim=-1)
        eps = torch.rand(x_e.shape[0], generator=generator)
        t_hat = eps * expert.terminated + (1.0 - eps) * policy.terminated
        gp = unit_norm_penalty(self.f_input_gradient(interpolate(x_e, x_p, eps), t_hat))
        return self.config.grad_penalty * gp, {"disc/grad_penalty": gp.detach()}

    def f_input_gradient(self, x: torch.Tensor, terminated: torch.Tensor) -> torch.Tensor:
        """``d f / d [s, a, s']`` per row of ``x = [s, a, s']``, by the chain rule through g and h:
        ``[dg/ds - dh/ds, dg/da, gamma (1 - terminated) dh/ds']`` (``dg/da`` = 0 for a state-only g).
        Equal to autograd's ``create_graph`` gradient of ``f`` (tested), in one backward pass."""
        o, a = self.obs_dim, self.act_dim
        obs, actions, next_obs = x[:, :o], x[:, o:o + a], x[:, o + a:]
        g_in = obs if self.config.state_only else torch.cat([obs, actions], dim=-1)
        grad_g = mlp_input_gradient(self.g, g_in)
        grad_h = mlp_input_gradient(self.h, torch.cat([obs, next_obs], dim=0))
        grad_h_s, grad_h_next = grad_h[: x.shape[0]], grad_h[x.shape[0]:]
        grad_a = torch.zeros_like(actions) if self.config.state_only else grad_g[:, o:]
        scale = (self.gamma * (1.0 - terminated)).unsqueeze(-1)
        return torch.cat([grad_g[:, :o] - grad_h_s, grad_a, scale * grad_h_next], dim=-1)
