"""Checkers of the lab exercises: a student's function against the library's own, with a one-sentence hint.

Each lab asks the student to write one key piece of the paper's algorithms (a function with a
``# TODO``), and the cell after it calls the matching checker::

    check_dac_discriminator_loss(dac_discriminator_loss)

A checker calls the student's function on seeded random batches and edge cases, compares what it
returns with the library (``dacairl.algorithms`` and ``dacairl.envs``), and prints either a pass message
or what is wrong, in a sentence or two, recognising the usual mistakes by name (a missing
``(1 - terminated)``, the penalty on expert rows only, ranking by the environment's reward, ...). A
student function that raises gets one sentence with the exception's message, never a traceback. The
checker returns a ``CheckResult``, truthy on a pass, so tests and graders can inspect it.

| checker | the student writes | compared with |
|---|---|---|
| ``check_dac_discriminator_loss`` | DAC's BCE sum + lambda * gradient penalty | ``DACDiscriminator.loss`` |
| ``check_wrap_absorbing`` | the absorbing-state form of transitions | ``dacairl.envs.wrap_absorbing`` |
| ``check_airl_discriminator`` | AIRL's f, logit and reward | ``AIRLDiscriminator`` f / logits / reward |
| ``check_mixed_actor_loss`` | ``alpha L_DAC + (1 - alpha) L_AIRL`` | ``MixedSAC.compute_loss_pi`` |
| ``check_augmented_set`` | the DAC-augmented expert set of size m | ``take_episodes``, ``concatenate`` |
| ``check_sac_losses`` | SAC's soft Bellman target and actor loss | ``SAC``'s target and ``compute_loss_pi`` |
| ``check_transfer_reward`` | g(s) plus the termination term gamma g(s_a) / (1 - gamma) | ``AIRLReward`` |
| ``check_walker_reward`` | BipedalWalker's reward of one step | the environment's own rewards |
| ``check_bootstrap_interval`` | the percentile-bootstrap interval of a mean over seeds | every resample |
| ``check_shaping_gap`` | what h adds to a return of f, in closed form | ``AIRLDiscriminator`` f and g |

Every checker is deterministic (its own seeds; the caller's torch random state is left as it was) and
takes well under a second on a CPU. ``dacairl.ui.labs`` holds the reference solutions and builds the
student notebooks.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable

import math

import numpy as np
import torch
from torch.nn import functional as F

from dacairl.algorithms.airl_reward import AIRLReward
from dacairl.algorithms.augment import rank_episodes
from dacairl.algorithms.discriminators import (AIRLDiscriminator, AIRLDiscriminatorConfig, DACDiscriminator,
                                               DACDiscriminatorConfig, DiscBatch)
from dacairl.algorithms.mixed import MixedSAC
from dacairl.data import TransitionDataset, concatenate, take_episodes
from dacairl.envs import env_info, make_env, wrap_absorbing
from dacairl.learners.replay import Batch
from dacairl.learners.sac import SAC, SACConfig

#: Relative and absolute tolerance of every comparison (float32 arithmetic in another order).
RTOL, ATOL = 1e-4, 1e-5


@dataclass
class CheckResult:
    """What a checker found: truthy when the student's function passed."""

    exercise: str
    """The exercise's name (the function the student completes)."""
    passed: bool
    """True when the function agreed with the library on every case."""
    message: str
    """The sentence the checker printed: the pass message, or what is wrong."""

    def __bool__(self) -> bool:
        return self.passed

    def __repr__(self) -> str:
        return f"CheckResult({self.exercise!r}, passed={self.passed})"

    def _ipython_display_(self) -> None:
        """Show nothing more in a notebook: the checker has printed its message."""


class _Hint(Exception):
    """Raised inside a checker with the sentence to show the student."""


def _describe_exception(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
    if len(text) > 200:
        text = text[:197] + "..."
    if isinstance(exc, NotImplementedError):
        return "Your function still raises NotImplementedError: complete its TODO first."
    if not text:
        return f"Your function raised {type(exc).__name__}."
    end = "" if text.endswith((".", "!", "?")) else "."
    return f"Your function raised {type(exc).__name__}: {text}{end}"


def _call(fn: Callable, *args: Any, **kwargs: Any) -> Any:
    """The student's ``fn(*args)``; an exception becomes a one-sentence ``_Hint``."""
    try:
        return fn(*args, **kwargs)
    except Exception as exc:  # noqa: BLE001 - any error of the student's code is reported, not raised
        raise _Hint(_describe_exception(exc)) from None


def _run(exercise: str, problem: Callable[[Callable], None], fn: Callable, success: str) -> CheckResult:
    """Run ``problem(fn)`` (raises ``_Hint`` on the first problem), print the verdict, return it."""
    if not callable(fn):
        result = CheckResult(exercise, False, f"Pass your function itself, e.g. check({exercise}), "
                                              f"not {type(fn).__name__}.")
    else:
        try:
            with torch.random.fork_rng(devices=[]):
                problem(fn)
            result = CheckResult(exercise, True, f"Correct! {success}")
        except _Hint as hint:
            result = CheckResult(exercise, False, str(hint))
        except Exception as exc:  # noqa: BLE001 - what the student returned broke a comparison
            result = CheckResult(exercise, False, "The checker could not use what your function returned ("
                                 + _describe_exception(exc).removeprefix("Your function raised ").rstrip(".")
                                 + "); compare its return value with the docstring.")
    print(("PASS  " if result.passed else "FAIL  ") + result.message)
    return result


def _close(a: Any, b: Any) -> bool:
    a, b = torch.as_tensor(a, dtype=torch.float64), torch.as_tensor(b, dtype=torch.float64)
    return a.shape == b.shape and bool(torch.allclose(a, b, rtol=RTOL, atol=ATOL))


def _tensor(value: Any, what: str, shape: tuple[int, ...]) -> torch.Tensor:
    """``value`` as a tensor of ``shape``, or a hint saying what the student returned instead."""
    if not isinstance(value, torch.Tensor):
        wrong_type = _Hint(f"{what} should be a tensor of shape {shape}, got {type(value).__name__}.")
        if not isinstance(value, (np.ndarray, np.number, int, float, list, tuple)) or isinstance(value, bool):
            raise wrong_type
        try:
            value = torch.as_tensor(np.asarray(value, dtype=np.float64))
        except (TypeError, ValueError):
            raise wrong_type from None
    if tuple(value.shape) != shape:
        extra = " (a scalar: average over the batch)" if shape == () else ""
        raise _Hint(f"{what} should have shape {shape}{extra}, got {tuple(value.shape)}.")
    if not bool(torch.isfinite(value).all()):
        raise _Hint(f"{what} contains NaN or inf.")
    return value


def _matching(value: torch.Tensor, variants: dict[str, Any]) -> str | None:
    """The hint of the first variant ``value`` equals, if any."""
    for hint, candidate in variants.items():
        if _close(value.detach(), torch.as_tensor(candidate).detach()):
            return hint
    return None


def _matching_number(value: float, variants: dict[str, float], tol: float) -> str | None:
    """The hint of the first variant the number ``value`` equals within ``tol`` (relative and absolute), if any."""
    return next((hint for hint, candidate in variants.items() if np.isclose(value, candidate, rtol=tol, atol=tol)),
                None)


def _matching_everywhere(values: list[torch.Tensor], variants: list[dict[str, Any]]) -> str | None:
    """The hint of the first mistake whose variant equals the student's value on every case.

    ``values[i]`` is the student's output on case ``i`` and ``variants[i]`` the mistakes computed on it,
    with the same hints as keys: one case can make two mistakes agree by chance, all cases do not.
    """
    for hint in variants[0]:
        if all(_close(v.detach(), torch.as_tensor(c[hint]).detach()) for v, c in zip(values, variants)):
            return hint
    return None


# ---------------------------------------------------------------------------------------------------
# 1. DAC's discriminator loss


def _dac_case(seed: int, batch: int, obs_dim: int, act_dim: int, grad_penalty: float, activation: str,
              steepness: float = 1.0):
    torch.manual_seed(seed)
    config = DACDiscriminatorConfig(hidden=(16, 16), activation=activation, grad_penalty=grad_penalty,
                                    bce_weight=1.0)
    disc = DACDiscriminator(obs_dim, act_dim, config)
    with torch.no_grad():  # a steeper D: its input gradients scale with the output layer's weights
        disc.net[-1].weight.mul_(steepness)
    gen = torch.Generator().manual_seed(1000 + seed)
    expert = torch.randn(batch, obs_dim + act_dim, generator=gen) + 0.5
    policy = torch.randn(batch, obs_dim + act_dim, generator=gen) - 0.5
    return disc, expert, policy


def _disc_batch(x: torch.Tensor, obs_dim: int) -> DiscBatch:
    zeros = torch.zeros(x.shape[0])
    return DiscBatch(x[:, :obs_dim], x[:, obs_dim:], x[:, :obs_dim], zeros)


def _input_gradient(D: Callable, x: torch.Tensor) -> torch.Tensor:
    x = x.detach().requires_grad_(True)
    (grad,) = torch.autograd.grad(D(x).sum(), x, create_graph=True)
    return grad


def _dac_reference(disc: DACDiscriminator, expert: torch.Tensor, policy: torch.Tensor,
                   eps_seed: int) -> torch.Tensor:
    """The library's loss of DAC's discriminator, BCE(D(expert), 1) + BCE(D(policy), 0) + lambda * GP (the
    sum of the two means, as google-research ``dac`` ``gail.py`` with tfgan's
    ``modified_discriminator_loss``)."""
    o = disc.obs_dim
    generator = torch.Generator().manual_seed(eps_seed)
    loss, _ = disc.loss(_disc_batch(expert, o), _disc_batch(policy, o), generator)
    return loss


def _dac_variants(D: Callable, expert: torch.Tensor, policy: torch.Tensor, eps: torch.Tensor,
                  lam: float) -> dict[str, torch.Tensor]:
    """The loss as the usual mistakes compute it, keyed by the hint that names each mistake."""
    logit_e, logit_p = D(expert), D(policy)
    ones, zeros = torch.ones_like(logit_e), torch.zeros_like(logit_p)
    bce = (F.binary_cross_entropy_with_logits(logit_e, ones)
           + F.binary_cross_entropy_with_logits(logit_p, zeros))
    w = eps[:, None]
    mixed = w * expert + (1 - w) * policy

    def penalty(x: torch.Tensor) -> torch.Tensor:
        return (_input_gradient(D, x).norm(dim=1) - 1).pow(2).mean()

    gp = penalty(mixed)
    grad = _input_gradient(D, mixed)
    return {
        "Your BCE terms are weighted 0.5 each: the loss is the SUM of the two means, "
        "BCE(D(expert), 1) + BCE(D(policy), 0).": 0.5 * bce + lam * gp,
        "Your penalty uses the expert rows only; it must use points between expert and policy rows, "
        "x~ = eps * expert + (1 - eps) * policy.": bce + lam * penalty(expert),
        "Your penalty uses the policy rows only; it must use points between expert and policy rows, "
        "x~ = eps * expert + (1 - eps) * policy.": bce + lam * penalty(policy),
        "Your penalty is mean(||grad||^2); it must pull the norm towards 1: mean((||grad|| - 1)^2).":
            bce + lam * grad.norm(dim=1).pow(2).mean(),
        "Your penalty takes one norm over the whole batch; take the norm of each row's gradient "
        "(dim=1), then the mean of (||grad|| - 1)^2.": bce + lam * (grad.norm() - 1).pow(2),
        "Your labels are swapped: expert rows have label 1, policy rows label 0.":
            F.binary_cross_entropy_with_logits(logit_e, zeros)
            + F.binary_cross_entropy_with_logits(logit_p, ones) + lam * gp,
        "Your penalty is missing its weight: multiply it by lambda (the grad_penalty argument).": bce + gp,
        "Use the grad_penalty argument as lambda, not a fixed 10.": bce + 10.0 * gp,
        "Your penalty is one-sided (it only penalises norms above 1); DAC's is two-sided, "
        "mean((||grad|| - 1)^2), which pulls every norm towards 1.":
            bce + lam * (grad.norm(dim=1) - 1).clamp(min=0).pow(2).mean(),
        "Your loss has no gradient penalty: add lambda * mean((||grad D(x~)|| - 1)^2).": bce,
        "Your interpolation puts eps on the policy rows. Either side gives a valid random interpolate "
        "(google-research dac's gail.py puts it on the policy rows), but this exercise's convention, which "
        "the checker's eps follows, is x~ = eps * expert + (1 - eps) * policy.":
            bce + lam * penalty(w * policy + (1 - w) * expert),
        "D returns logits: use binary_cross_entropy_with_logits on them as they are "
        "(you applied a sigmoid first).":
            F.binary_cross_entropy_with_logits(torch.sigmoid(logit_e), ones)
            + F.binary_cross_entropy_with_logits(torch.sigmoid(logit_p), zeros) + lam * gp,
        "Your BCE terms are sums over the batch; each must be a mean.":
            F.binary_cross_entropy_with_logits(logit_e, ones, reduction="sum")
            + F.binary_cross_entropy_with_logits(logit_p, zeros, reduction="sum") + lam * gp,
        "Your penalty is a sum over rows; it must be the mean of (||grad|| - 1)^2.":
            bce + lam * (grad.norm(dim=1) - 1).pow(2).sum(),
    }


#: (seed, batch, obs_dim, act_dim, lambda, activation, steepness, what the case is) of
#: ``check_dac_discriminator_loss``; a steepness above 1 scales D's output layer, so that some gradient norms
#: at x~ lie above 1 and some below (a one-sided penalty then differs from the two-sided one).
DAC_CASES = (
    (0, 16, 3, 2, 10.0, "tanh", 1.0, "a random batch of 16 rows with lambda = 10"),
    (1, 1, 2, 1, 10.0, "tanh", 1.0, "a batch of one row"),
    (2, 8, 4, 2, 3.0, "relu", 1.0, "lambda = 3 and a ReLU discriminator"),
    (3, 8, 3, 1, 0.0, "tanh", 1.0, "lambda = 0 (no penalty)"),
    (4, 16, 3, 2, 10.0, "tanh", 6.0, "a steep discriminator (gradient norms on both sides of 1)"),
)


def _dac_problem(fn: Callable) -> None:
    runs = []
    for seed, batch, obs_dim, act_dim, lam, activation, steepness, what in DAC_CASES:
        disc, expert, policy = _dac_case(seed, batch, obs_dim, act_dim, lam, activation, steepness)
        eps_seed = 2000 + seed
        eps = torch.rand(batch, generator=torch.Generator().manual_seed(eps_seed))
        loss = _tensor(_call(fn, disc.score, expert.clone(), policy.clone(), eps.clone(), lam),
                       "Your loss", ())
        reference = _dac_reference(disc, expert, policy, eps_seed)
        runs.append((disc, expert, policy, eps, lam, what, loss, reference))
    for disc, expert, policy, eps, lam, what, loss, reference in runs:
        if not _close(loss.detach(), reference.detach()):
            variants = [_dac_variants(r[0].score, *r[1:5]) for r in runs]
            hint = _matching_everywhere([r[6] for r in runs], variants)
            if hint is None:
                hint = (f"On {what} your loss is {loss.item():.5f}, the reference {reference.item():.5f}; "
                        "check the two BCE terms and the penalty on x~ = eps * expert + (1 - eps) * policy.")
            raise _Hint(hint)
    for disc, expert, policy, eps, lam, what, loss, reference in runs:
        if lam == 0:
            continue
        if not loss.requires_grad:
            raise _Hint("Your loss has the right value but no gradient: do not detach it or use .item().")
        params = list(disc.net.parameters())
        got = torch.autograd.grad(loss, params, allow_unused=True)
        want = torch.autograd.grad(reference, params)
        if any(g is None or not _close(g, w) for g, w in zip(got, want)):
            raise _Hint("Your loss has the right value but the wrong gradient for D's weights: compute grad "
                        "D(x~) with torch.autograd.grad(..., create_graph=True) so the penalty trains D.")


def check_dac_discriminator_loss(fn: Callable) -> CheckResult:
    """Check ``fn(D, expert_x, policy_x, eps, grad_penalty) -> scalar loss`` against DAC's discriminator."""
    return _run("dac_discriminator_loss", _dac_problem, fn,
                "BCE(D(expert), 1) + BCE(D(policy), 0) + lambda * mean((||grad D(x~)|| - 1)^2), "
                "as DAC trains D.")


# ---------------------------------------------------------------------------------------------------
# 2. Absorbing states


def _episodes(seed: int, spec: tuple[tuple[int, str], ...], obs_dim: int = 3, act_dim: int = 2):
    """Transitions of episodes ``(length, end)`` with end 'terminated', 'truncated' or 'open'."""
    rng = np.random.default_rng(seed)
    obs, actions, next_obs, terminated, truncated = [], [], [], [], []
    for length, end in spec:
        states = rng.normal(size=(length + 1, obs_dim)).astype(np.float32)
        obs.append(states[:-1])
        next_obs.append(states[1:])
        actions.append(rng.uniform(0.2, 1.0, size=(length, act_dim)).astype(np.float32)
                       * rng.choice([-1, 1], size=(length, act_dim)))
        flags = np.zeros(length, bool)
        terminated.append(flags.copy())
        truncated.append(flags.copy())
        if end == "terminated":
            terminated[-1][-1] = True
        elif end == "truncated":
            truncated[-1][-1] = True
    return tuple(np.concatenate(a) for a in (obs, actions, next_obs, terminated, truncated))


#: (seed, episodes as (length, end), what the case is) of ``check_wrap_absorbing``.
ABSORBING_CASES = (
    (0, ((4, "terminated"), (3, "truncated"), (5, "terminated"), (2, "open")),
     "two terminated episodes, a truncated one and an unfinished one"),
    (1, ((3, "truncated"), (4, "open")), "transitions with no termination at all"),
    (2, ((1, "terminated"),), "a single transition that terminates"),
    (3, ((1, "terminated"), (1, "terminated"), (2, "truncated")), "two one-step episodes that terminate"),
)


def _absorbing_problem(fn: Callable) -> None:
    for seed, spec, what in ABSORBING_CASES:
        obs, actions, next_obs, terminated, truncated = _episodes(seed, spec)
        ref = wrap_absorbing(obs, actions, next_obs, terminated)
        out = _call(fn, obs.copy(), actions.copy(), next_obs.copy(), terminated.copy(), truncated.copy())
        if not isinstance(out, (tuple, list)) or len(out) != 3:
            raise _Hint("Return three arrays: (obs, actions, next_obs) in the absorbing representation.")
        try:
            w_obs, w_act, w_next = (np.asarray(a, dtype=np.float64) for a in out)
        except (TypeError, ValueError):
            raise _Hint("Return three arrays: (obs, actions, next_obs) in the absorbing "
                        "representation.") from None
        _absorbing_diagnose(w_obs, w_act, w_next, obs, actions, next_obs, terminated, truncated, ref, what)


def _absorbing_diagnose(w_obs, w_act, w_next, obs, actions, next_obs, terminated, truncated, ref,
                        what) -> None:
    n, d = obs.shape
    k = int(terminated.sum())
    s_a = np.append(np.zeros(d), 1.0)
    widths = (("obs", w_obs, d + 1), ("next_obs", w_next, d + 1), ("actions", w_act, actions.shape[1]))
    for name, a, width in widths:
        if a.ndim != 2 or a.shape[1] != width:
            if name != "actions" and a.ndim == 2 and a.shape[1] == d:
                raise _Hint(f"Your {name} has no indicator feature: every observation gets one extra "
                            "feature, 0 on ordinary states and 1 in the absorbing state.")
            raise _Hint(f"Your {name} has shape {a.shape}; expected (rows, {width}).")
    rows = {len(w_obs), len(w_act), len(w_next)}
    if len(rows) > 1:
        raise _Hint(f"Your obs, actions and next_obs have different numbers of rows ({sorted(rows)}).")
    got_rows = rows.pop()
    if got_rows != n + k:
        if got_rows == n + k + int(truncated.sum()) and truncated.any():
            raise _Hint("You also wrapped truncations: only a true termination (terminated=True) leads to "
                        "the absorbing state; a time-limit truncation keeps its real next state.")
        if got_rows == n and k:
            raise _Hint("There are no self-loop rows: append one (s_a, 0, s_a) row per true termination.")
        raise _Hint(f"On {what}: expected {n} + {k} (one self-loop row per termination) = {n + k} rows, "
                    f"got {got_rows}.")
    want = np.concatenate([ref.obs, ref.actions, ref.next_obs], axis=1).astype(np.float64)
    got = np.concatenate([w_obs, w_act, w_next], axis=1)
    if np.allclose(got, want, rtol=RTOL, atol=ATOL):
        return
    if np.allclose(np.sort(got, axis=0), np.sort(want, axis=0), rtol=RTOL, atol=ATOL) and np.allclose(
            got[np.lexsort(got.T)], want[np.lexsort(want.T)], rtol=RTOL, atol=ATOL):
        raise _Hint("Your rows are right but in another order: keep the N transitions first, in order, "
                    "then append the self-loop rows.")
    plain = ~terminated
    if not np.allclose(w_obs[:n, :d], obs, rtol=RTOL, atol=ATOL) or not np.allclose(w_act[:n], actions):
        raise _Hint("The first N rows must be the original transitions (obs with the indicator, actions "
                    "unchanged), in order; the self-loop rows come after them.")
    if truncated.any() and np.allclose(w_next[:n][truncated], s_a, atol=ATOL):
        raise _Hint("You also wrapped truncations: a time-limit truncation keeps its real next state "
                    "(with indicator 0); only terminated=True leads to the absorbing state.")
    if not np.allclose(w_obs[:n, d], 0) or not np.allclose(w_next[:n][plain, d], 0):
        raise _Hint("The indicator must be 0 on every ordinary state (in obs and next_obs); it is 1 only "
                    "in the absorbing state.")
    if not np.allclose(w_next[:n][plain, :d], next_obs[plain], rtol=RTOL, atol=ATOL):
        if truncated.any() and not np.allclose(w_next[:n][truncated, :d], next_obs[truncated]):
            raise _Hint("You also wrapped truncations: a time-limit truncation keeps its real next state "
                        "(with indicator 0); only terminated=True leads to the absorbing state.")
        raise _Hint("A transition that does not terminate must keep its real next state (with indicator 0).")
    absorbing_targets = np.concatenate([w_next[:n][terminated], w_obs[n:], w_next[n:]])
    if not np.allclose(absorbing_targets, s_a, atol=ATOL):
        if np.allclose(w_next[:n][terminated, :d], next_obs[terminated]):
            raise _Hint("The absorbing state is zeros with the indicator 1, [0, ..., 0, 1]; not the last "
                        "observation with its indicator set.")
        if not np.allclose(w_next[:n][terminated], s_a, atol=ATOL):
            raise _Hint("A true termination's next state must be the absorbing state [0, ..., 0, 1].")
        if not np.allclose(w_obs[n:], s_a, atol=ATOL):
            raise _Hint("Each self-loop row starts in the absorbing state [0, ..., 0, 1].")
        raise _Hint("The self-loop must return to the absorbing state: (s_a, 0, s_a).")
    if not np.allclose(w_act[n:], 0):
        raise _Hint("The absorbing state's action must be the zero action (the policy has no choice there).")
    raise _Hint(f"On {what} your transitions differ from the reference; compare them with "
                "dacairl.envs.wrap_absorbing.")


def check_wrap_absorbing(fn: Callable) -> CheckResult:
    """Check ``fn(obs, actions, next_obs, terminated, truncated) -> (obs, actions, next_obs)``."""
    return _run("wrap_absorbing", _absorbing_problem, fn,
                "Only true terminations lead to s_a = [0, ..., 0, 1], which loops to itself with the zero "
                "action.")


# ---------------------------------------------------------------------------------------------------
# 3. AIRL's discriminator


#: (seed, batch, gamma, log pi scale, what the case is) of ``check_airl_discriminator``.
AIRL_CASES = (
    (0, 12, 0.99, 1.0, "a random batch of 12 with gamma = 0.99"),
    (1, 6, 0.9, 1.0, "gamma = 0.9"),
    (2, 1, 0.99, 1.0, "a batch of one terminated transition"),
    (3, 4, 0.99, 60.0, "a very confident discriminator (|logit| about 60)"),
)


def _airl_case(seed: int, batch: int, gamma: float, logp_scale: float, obs_dim: int = 3):
    torch.manual_seed(seed)
    config = AIRLDiscriminatorConfig(reward_hidden=(16,), potential_hidden=(16,))
    disc = AIRLDiscriminator(obs_dim, 2, gamma, config)
    gen = torch.Generator().manual_seed(3000 + seed)
    obs, next_obs = torch.randn(batch, obs_dim, generator=gen), torch.randn(batch, obs_dim, generator=gen)
    terminated = (torch.arange(batch) % 3 == 0).float() if batch > 1 else torch.ones(1)
    if logp_scale > 1:
        log_prob = logp_scale * torch.where(torch.arange(batch) % 2 == 0, 1.0, -1.0)
    else:
        log_prob = -torch.rand(batch, generator=gen) * 4.0
    return disc, DiscBatch(obs, torch.zeros(batch, 2), next_obs, terminated, log_prob)


def _airl_problem(fn: Callable) -> None:
    for seed, batch_size, gamma, logp_scale, what in AIRL_CASES:
        disc, batch = _airl_case(seed, batch_size, gamma, logp_scale)
        with torch.no_grad():
            f_ref, logit_ref, reward_ref = disc.f(batch), disc.logits(batch), disc.reward(batch)
            g, h = disc.g(batch.obs).squeeze(-1), disc.h(batch.obs).squeeze(-1)
            h_next = disc.h(batch.next_obs).squeeze(-1)

        def g_fn(x: torch.Tensor) -> torch.Tensor:
            return disc.g(x).squeeze(-1)

        def h_fn(x: torch.Tensor) -> torch.Tensor:
            return disc.h(x).squeeze(-1)

        out = _call(fn, g_fn, h_fn, batch.obs.clone(), batch.next_obs.clone(), batch.terminated.clone(),
                    batch.log_prob.clone(), gamma)
        if not isinstance(out, (tuple, list)) or len(out) != 3:
            raise _Hint("Return three tensors: (f, logit, reward), each of shape (B,).")
        shape = (batch_size,)
        f = _tensor(out[0], "Your f", shape).detach()
        t, logp = batch.terminated, batch.log_prob
        if not _close(f, f_ref):
            hint = _matching(f, {
                "Your f keeps h(s') after a true termination: multiply gamma * h(s') by (1 - terminated).":
                    g + gamma * h_next - h,
                "Your f is missing gamma: the shaping term is gamma * (1 - terminated) * h(s').":
                    g + (1 - t) * h_next - h,
                "Your f adds h(s); the shaping is gamma * (1 - terminated) * h(s') - h(s).":
                    g + gamma * (1 - t) * h_next + h,
                "Your f swaps s and s' in the shaping term: gamma * (1 - terminated) * h(s') - h(s).":
                    g + gamma * (1 - t) * h - h_next,
                "Use the gamma argument, not a fixed 0.99.": g + 0.99 * (1 - t) * h_next - h,
                "Your f is missing g(s): f = g(s) + gamma * (1 - terminated) * h(s') - h(s).":
                    gamma * (1 - t) * h_next - h,
            })
            raise _Hint(hint or f"On {what} your f differs from g(s) + gamma (1 - terminated) h(s') - h(s).")
        logit = _tensor(out[1], "Your logit", shape).detach()
        if not _close(logit, logit_ref):
            hint = _matching(logit, {
                "Your logit adds log pi; it is f - log pi(a|s).": f_ref + logp,
                "Your logit is missing log pi: it is f - log pi(a|s).": f_ref,
                "Return the logit f - log pi, not D = sigmoid(f - log pi).": torch.sigmoid(logit_ref),
            })
            raise _Hint(hint or f"On {what} your logit differs from f - log pi(a|s).")
        try:
            reward = _tensor(out[2], "Your reward", shape).detach()
        except _Hint as hint:
            if "NaN or inf" in str(hint):
                raise _Hint("Your reward is inf or NaN for a confident discriminator: log D - log(1 - D) "
                            "simplifies to the logit itself, with no sigmoid or log to overflow.") from None
            raise
        if not _close(reward, reward_ref):
            hint = _matching(reward, {
                "Your reward has the wrong sign: log D - log(1 - D) = f - log pi is high where D says "
                "expert.":
                    -reward_ref,
                "Your reward is f; the learner's reward is log D - log(1 - D) = f - log pi.": f_ref,
                "Your reward is log D; it is log D - log(1 - D), which equals the logit.":
                    F.logsigmoid(logit_ref),
            })
            raise _Hint(hint or f"On {what} your reward differs from log D - log(1 - D) = f - log pi.")


def check_airl_discriminator(fn: Callable) -> CheckResult:
    """Check ``fn(g, h, obs, next_obs, terminated, log_prob, gamma) -> (f, logit, reward)``."""
    return _run("airl_discriminator", _airl_problem, fn,
                "f = g(s) + gamma (1 - terminated) h(s') - h(s), logit and reward f - log pi(a|s).")


# ---------------------------------------------------------------------------------------------------
# 4. The mixed actor loss of DAC-regulated AIRL


#: (seed, alpha, DAC temperature, AIRL temperature) of ``check_mixed_actor_loss``.
MIXED_CASES = ((0, 1.0, 0.2, 1.0), (1, 0.0, 0.2, 1.0), (2, 0.5, 0.2, 1.0), (3, 0.25, 0.05, 0.7),
               (4, 0.8, 0.3, 1.0))


def _mixed_agent(seed: int, alpha: float, temp_dac: float, temp_airl: float) -> MixedSAC:
    torch.manual_seed(seed)
    config = SACConfig(hidden=(16, 16), init_temperature=temp_dac)
    return MixedSAC(3, 2, [-1.0, -1.0], [1.0, 1.0], config, alpha, reward_fn=lambda batch: None,
                    airl_temperature=temp_airl)


def _mixed_problem(fn: Callable) -> None:
    runs = []
    for seed, alpha, temp_dac, temp_airl in MIXED_CASES:
        agent = _mixed_agent(seed, alpha, temp_dac, temp_airl)
        obs = torch.randn(10, 3, generator=torch.Generator().manual_seed(4000 + seed))
        batch = Batch(obs, torch.zeros(10, 2), torch.zeros(10), obs, torch.zeros(10))
        torch.manual_seed(5000 + seed)
        reference, _ = agent.compute_loss_pi(batch)
        torch.manual_seed(5000 + seed)  # the same sample a~ as the library's
        action, logp = agent.actor(obs)
        q_dac, q_airl = agent.critic(obs, action), agent.critic_airl(obs, action)
        loss = _tensor(_call(fn, logp, q_dac, q_airl, alpha, temp_dac, temp_airl), "Your loss", ())
        runs.append((agent, loss, reference, (logp, q_dac, q_airl, alpha, temp_dac, temp_airl)))
    for agent, loss, reference, inputs in runs:
        if not _close(loss.detach(), reference.detach()):
            hint = _matching_everywhere([r[1] for r in runs], [_mixed_variants(*r[3]) for r in runs])
            alpha = inputs[3]
            raise _Hint(hint or f"At alpha = {alpha} your loss is {loss.item():.5f}, the reference "
                                f"{reference.item():.5f}; L_X = mean(temp_X * log pi - min over the twin "
                                "critics of Q_X).")
    for agent, loss, reference, _ in runs:
        if not loss.requires_grad:
            raise _Hint("Your loss has the right value but no gradient: do not detach it or use .item().")
        params = list(agent.actor.parameters())
        got = torch.autograd.grad(loss, params, allow_unused=True)
        want = torch.autograd.grad(reference, params)
        if any(g is None or not _close(g, w) for g, w in zip(got, want)):
            raise _Hint("Your loss has the right value but the wrong gradient for the actor: keep log pi and "
                        "the critics' values in the graph (no .detach()).")


def _mixed_variants(logp, q_dac, q_airl, alpha, temp_dac, temp_airl) -> dict[str, torch.Tensor]:
    """The mixed loss as the usual mistakes compute it, keyed by the hint that names each mistake."""
    logp, q_dac, q_airl = logp.detach(), q_dac.detach(), q_airl.detach()

    def actor_loss(temp: float, q: torch.Tensor) -> torch.Tensor:
        return (temp * logp - q.min(0).values).mean()

    l_dac, l_airl = actor_loss(temp_dac, q_dac), actor_loss(temp_airl, q_airl)
    return {
        "Your alpha weighs the wrong term: alpha goes with L_DAC and (1 - alpha) with L_AIRL.":
            alpha * l_airl + (1 - alpha) * l_dac,
        "Take the minimum of the two critics (clipped double Q), not their mean.":
            alpha * (temp_dac * logp - q_dac.mean(0)).mean()
            + (1 - alpha) * (temp_airl * logp - q_airl.mean(0)).mean(),
        "Use both twin critics' minimum, not the first critic alone.":
            alpha * (temp_dac * logp - q_dac[0]).mean() + (1 - alpha) * (temp_airl * logp - q_airl[0]).mean(),
        "Your signs are flipped: each actor loss is temperature * log pi - Q (the actor minimises it).":
            -(alpha * l_dac + (1 - alpha) * l_airl),
        "Each term needs its own entropy temperature: L_X = mean(temp_X * log pi - min Q_X).":
            alpha * actor_loss(1.0, q_dac) + (1 - alpha) * actor_loss(1.0, q_airl),
        "The temperatures are swapped: temp_dac goes with L_DAC, temp_airl with L_AIRL.":
            alpha * actor_loss(temp_airl, q_dac) + (1 - alpha) * actor_loss(temp_dac, q_airl),
        "Your loss is missing the (1 - alpha) weight on L_AIRL.": alpha * l_dac + l_airl,
    }


def check_mixed_actor_loss(fn: Callable) -> CheckResult:
    """Check ``fn(log_prob, q_dac, q_airl, alpha, temp_dac, temp_airl) -> scalar loss`` (``MixedSAC``'s)."""
    return _run("mixed_actor_loss", _mixed_problem, fn,
                "alpha L_DAC + (1 - alpha) L_AIRL: alpha = 1 is DAC's actor loss, alpha = 0 AIRL's.")


# ---------------------------------------------------------------------------------------------------
# 5. The DAC-augmented expert set

#: The environment whose shapes the augmentation checker's synthetic data has.
AUGMENT_ENV = "InvertedPendulum-v5"

#: The arrays of the exercise's dicts (the expert set's keys), in the order the checker compares them.
AUGMENT_KEYS = ("obs", "actions", "rewards", "episode_ids")


def _dataset(seed: int, lengths: tuple[int, ...], episode_rewards: tuple[float, ...]) -> TransitionDataset:
    """Whole episodes of the given lengths; each reward is its episode's value plus noise of 0.01."""
    info = env_info(AUGMENT_ENV)
    rng = np.random.default_rng(seed)
    n = sum(lengths)
    ids = np.repeat(np.arange(len(lengths)), lengths)
    rewards = np.repeat(np.asarray(episode_rewards), lengths) + 0.01 * rng.normal(size=n)
    last = np.append(ids[1:] != ids[:-1], True)
    return TransitionDataset(
        obs=rng.normal(size=(n, info.obs_dim)).astype(np.float32),
        actions=rng.uniform(-3, 3, size=(n, info.act_dim)).astype(np.float32),
        next_obs=rng.normal(size=(n, info.obs_dim)).astype(np.float32),
        rewards=rewards.astype(np.float32), terminated=np.zeros(n, bool), truncated=last,
        episode_ids=ids.astype(np.int64), meta={"env_id": AUGMENT_ENV})


def _augment_score(obs: np.ndarray, actions: np.ndarray) -> np.ndarray:
    """The synthetic discriminator score of ``check_augmented_set``: it reads the observations and the actions
    (a score of the observations alone would let ``score(obs, zeros)`` pass)."""
    return (np.asarray(obs)[:, 0] + np.asarray(actions)[:, 0]).astype(np.float64)


#: (m - n, with a score?, what the case is) of ``check_augmented_set``; the pool has 23 transitions.
AUGMENT_CASES = ((10, False, "no filter, m = n + 10"), (10, True, "ranking by score, m = n + 10"),
                 (1, True, "m = n + 1"), (6, True, "m = n + 6"), (13, True, "m = n + 13"))


def _augment_data() -> tuple[TransitionDataset, TransitionDataset]:
    """The expert set (12 transitions) and the pool of DAC rollouts (23) of ``check_augmented_set``: ranking
    the pool by mean reward, by return, by mean score, by total score, by the score of zero actions, or worst
    first all keep other rows, and so does skipping an episode that does not fit whole."""
    return (_dataset(6000, (4, 3, 5), (1.0, 1.0, 1.0)),
            _dataset(6005, (3, 5, 2, 4, 6, 3), (0.9, 0.2, 1.0, -0.5, 0.5, 0.1)))


def _plain(ds: TransitionDataset) -> dict[str, np.ndarray]:
    return {key: getattr(ds, key).copy() for key in AUGMENT_KEYS}


def _episodes_of(pool: TransitionDataset) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(ids, first rows, lengths) of the pool's episodes, ids ascending."""
    return np.unique(pool.episode_ids, return_index=True, return_counts=True)


def _ranked(pool: TransitionDataset, values: np.ndarray | None) -> np.ndarray:
    """Episode positions from the highest ``values`` down (ties: lower id first); id order without values."""
    ids, _, _ = _episodes_of(pool)
    return np.arange(len(ids)) if values is None else np.argsort(-values, kind="stable")


def _take_rows(pool: TransitionDataset, order: np.ndarray, need: int, *, skip_unfit: bool = False,
               cut_keeps_end: bool = False) -> np.ndarray:
    """Pool rows of whole episodes in ``order`` until ``need``, the last one cut, in id order; the variants
    skip episodes that do not fit whole (then cut the first skipped one) or keep a cut episode's last rows."""
    _, starts, lengths = _episodes_of(pool)
    rows: list[int] = []
    for e in order:
        room = need - len(rows)
        if room <= 0:
            break
        if skip_unfit and lengths[e] > room:
            continue
        take = min(int(lengths[e]), room)
        first = starts[e] + lengths[e] - take if cut_keeps_end else starts[e]
        rows.extend(range(first, first + take))
    if skip_unfit and len(rows) < need:  # nothing fitted whole any more: cut the best one not taken
        for e in order:
            if starts[e] not in rows:
                rows.extend(range(starts[e], starts[e] + need - len(rows)))
                break
    return np.sort(np.asarray(rows, dtype=np.int64))


def _augment_reference(expert: TransitionDataset, pool: TransitionDataset, need: int,
                       score) -> dict[str, np.ndarray]:
    """The library's augmented set: ``rank_episodes`` (or id order), ``take_episodes``, ``concatenate``."""
    order = np.unique(pool.episode_ids) if score is None else rank_episodes(pool, score)[0]
    return _plain(concatenate([expert, take_episodes(pool, order, need)]))


def _reference_rows(pool: TransitionDataset, need: int, score) -> np.ndarray:
    _, starts, lengths = _episodes_of(pool)
    values = None if score is None else np.add.reduceat(score(pool.obs, pool.actions), starts) / lengths
    return _take_rows(pool, _ranked(pool, values), need)


def _row_variants(pool: TransitionDataset, need: int, score) -> dict[str, np.ndarray]:
    """The pool rows the usual mistakes choose (sorted), keyed by the hint that names each mistake."""
    _, starts, lengths = _episodes_of(pool)
    mean_reward = np.add.reduceat(pool.rewards.astype(np.float64), starts) / lengths
    s = _augment_score(pool.obs, pool.actions)
    s_zero = _augment_score(pool.obs, np.zeros_like(pool.actions))
    mean_score = None if score is None else np.add.reduceat(s, starts) / lengths

    def by(values: np.ndarray | None, **kind: bool) -> np.ndarray:
        return _take_rows(pool, _ranked(pool, values), need, **kind)

    return {
        "You ranked episodes by the environment's reward; an imitation learner has no reward: rank them by "
        "the discriminator's score.": by(mean_reward),
        "You ranked episodes by the environment's return; an imitation learner has no reward: rank them by "
        "the discriminator's mean score.": by(mean_reward * lengths),
        "You kept the lowest-scored episodes: rank from the best (highest) mean score down.":
            by(-np.add.reduceat(s, starts) / lengths),
        "You ranked episodes by their total score, which favours long episodes; rank by the mean score.":
            by(np.add.reduceat(s, starts)),
        "You called score with zero actions; pass the pool's own actions: score(pool['obs'], "
        "pool['actions']).": by(np.add.reduceat(s_zero, starts) / lengths),
        "You ranked single transitions; rank whole episodes by their mean score, then take them in that "
        "order.": np.sort(np.argsort(-s, kind="stable")[:need]),
        "Without a score, take the rollouts' episodes in order (their ids), from the first; with one, rank "
        "them by it.": by(None),
        "You skipped an episode that did not fit whole and took a lower-ranked one; take the episodes "
        "strictly in rank order and cut the one that does not fit.": by(mean_score, skip_unfit=True),
        "You cut the last episode at its end; keep its FIRST transitions (a cut episode is its beginning, "
        "as dacairl.data.take_episodes cuts it).": by(mean_score, cut_keeps_end=True),
    }


def _pool_index(rows: np.ndarray, pool_obs: np.ndarray) -> np.ndarray | None:
    """Where each of ``rows`` is in ``pool_obs`` (exact: the data is continuous); None if one is not."""
    where = {r.tobytes(): i for i, r in enumerate(pool_obs)}
    index = [where.get(np.ascontiguousarray(r).tobytes()) for r in rows]
    return None if any(i is None for i in index) else np.asarray(index, dtype=np.int64)


def _augment_problem(fn: Callable) -> None:
    expert, pool = _augment_data()
    n = len(expert)
    runs = []
    for extra, with_score, what in AUGMENT_CASES:
        m, score = n + extra, (_augment_score if with_score else None)
        out = _call(fn, _plain(expert), _plain(pool), m, score)
        if not isinstance(out, dict) or "obs" not in out:
            raise _Hint("Return a dict of arrays with the same keys as the expert set ('obs', 'actions', "
                        "'rewards', 'episode_ids').")
        missing = [key for key in AUGMENT_KEYS if key not in out]
        if missing:
            raise _Hint(f"Your dict lacks {', '.join(repr(k) for k in missing)}: return every array of the "
                        "expert set, each with the same rows.")
        got = np.asarray(out["obs"], dtype=np.float32)
        if got.ndim != 2 or got.shape[1] != expert.obs.shape[1]:
            raise _Hint(f"Your 'obs' has shape {got.shape}; expected ({m}, {expert.obs.shape[1]}).")
        _augment_structure(got, expert, pool, m)
        for key in AUGMENT_KEYS[1:]:
            if len(out[key]) != len(got):
                raise _Hint(f"Your '{key}' has {len(out[key])} rows but 'obs' has {len(got)}: take the same "
                            "rows of every array.")
        runs.append((out, got, extra, score, what))
    _augment_rows(pool, n, runs)
    refs = [_augment_reference(expert, pool, extra, score) for _, _, extra, score, _ in runs]
    for (out, _, _, _, what), ref in zip(runs, refs):
        for key in ("actions", "rewards"):
            mine = np.asarray(out[key], dtype=ref[key].dtype).reshape(ref[key].shape)
            if not np.array_equal(mine, ref[key]):
                raise _Hint(f"Your '{key}' are not the rows you chose for 'obs' (on {what}): index every "
                            "array with the same rows, pool[key][rows].")
    for (out, got, _, _, what), ref in zip(runs, refs):
        ids = np.asarray(out["episode_ids"])
        if not np.array_equal(ids, ref["episode_ids"]):
            rows = _pool_index(got[n:], pool.obs)
            plain_ids = np.concatenate([expert.episode_ids, pool.episode_ids[rows]])
            if np.array_equal(ids, plain_ids):
                raise _Hint("Your episode ids clash: an expert episode and a DAC episode share an id. Shift "
                            "the pool's ids past the expert's (by its largest id + 1), as "
                            "dacairl.data.concatenate does.")
            raise _Hint(f"On {what} your 'episode_ids' differ from the reference: the expert's as they are, "
                        "then the pool's rows' ids shifted by the expert's largest id + 1.")


def _augment_structure(got: np.ndarray, expert: TransitionDataset, pool: TransitionDataset, m: int) -> None:
    """The expert set first and whole, exactly m rows, the rest rows of the pool."""
    n = len(expert)
    in_expert = _rows_in(expert.obs, got)
    if not in_expert.all():
        raise _Hint(f"Your set lacks {int((~in_expert).sum())} of the {n} expert transitions: keep the "
                    "expert set whole and only add DAC rollouts.")
    if not np.array_equal(got[:n], expert.obs):
        raise _Hint("Put the expert transitions first, in their order, then the DAC rollouts.")
    if len(got) > m:
        raise _Hint(f"Your set has {len(got)} transitions, more than m = {m}: cut the last episode you add "
                    "to fit exactly.")
    if len(got) < m:
        raise _Hint(f"Your set has {len(got)} transitions, fewer than m = {m}: add DAC rollouts until it "
                    "has m.")
    if _pool_index(got[n:], pool.obs) is None:
        raise _Hint("The rows after the expert set must be transitions of the DAC rollouts (the pool).")


def _rows_in(rows: np.ndarray, table: np.ndarray) -> np.ndarray:
    """Which of ``rows`` occur in ``table`` (exactly; the data is continuous, so rows are unique)."""
    return np.array([bool(np.all(table == r, axis=1).any()) for r in rows], dtype=bool)


def _augment_rows(pool: TransitionDataset, n: int, runs: list) -> None:
    """Which pool rows each case added, against the library's rule; a wrong choice is matched to a mistake
    that makes it on every case (without a score, the library's id order also counts as that mistake's)."""
    chosen = [_pool_index(got[n:], pool.obs) for _, got, _, _, _ in runs]
    wanted = [_reference_rows(pool, extra, score) for _, _, extra, score, _ in runs]
    if all(np.array_equal(np.sort(c), w) for c, w in zip(chosen, wanted)):
        for c, w in zip(chosen, wanted):
            if not np.array_equal(c, w):
                raise _Hint("Your rows are the right ones but not in id order: keep the added episodes in "
                            "the pool's order (dacairl.data.take_episodes sorts them back by id), not in "
                            "rank order.")
        return
    variants = [_row_variants(pool, extra, score) for _, _, extra, score, _ in runs]
    for hint in variants[0]:
        if all(np.array_equal(np.sort(c), v[hint]) or (run[3] is None and np.array_equal(np.sort(c), w))
               for c, w, v, run in zip(chosen, wanted, variants, runs)):
            raise _Hint(hint)
    what, score = next((run[4], run[3]) for c, w, run in zip(chosen, wanted, runs)
                       if not np.array_equal(np.sort(c), w))
    if score is None:
        raise _Hint(f"On {what}: without a score, add the rollouts' episodes in id order until the set has "
                    "m rows.")
    raise _Hint(f"On {what}: add whole episodes from the best mean score(obs, actions) down (ties: lower id "
                "first), and cut the last one to fit.")


def check_augmented_set(fn: Callable) -> CheckResult:
    """Check ``fn(expert, pool, m, score=None) -> augmented set`` (dicts of arrays), as ``augment`` does."""
    return _run("augmented_set", _augment_problem, fn,
                "The expert set is kept whole and DAC rollouts fill it to exactly m, ranked by score, never "
                "by reward, every array on the same rows and the episode ids kept unique.")


# ---------------------------------------------------------------------------------------------------
# 6. SAC's soft Bellman target and actor loss


#: (seed, batch, gamma, temperature, terminated rows, truncated rows, what the case is) of
#: ``check_sac_losses``.
SAC_CASES = (
    (0, 12, 0.99, 0.2, (0, 5), (3, 5, 9), "a batch of 12 with terminations and truncations (row 5 both: a "
                                          "fall on the last step of the time limit)"),
    (1, 6, 0.9, 1.0, (), (2,), "gamma = 0.9, no termination"),
    (2, 1, 0.99, 0.5, (0,), (), "a batch of one terminated transition"),
    (3, 8, 0.99, 0.0, (1, 4), (6,), "temperature 0 (no entropy term)"),
    (4, 10, 0.95, 0.05, (3,), (0, 7), "gamma = 0.95 and a small temperature"),
)


def _sac_agent(seed: int, temperature: float) -> SAC:
    torch.manual_seed(seed)
    agent = SAC(3, 2, [-1.0, -1.0], [1.0, 1.0], SACConfig(hidden=(16, 16)))
    with torch.no_grad():  # the temperature of the case (log 0 = -inf: temperature 0)
        agent.log_temperature.fill_(math.log(temperature) if temperature > 0 else -math.inf)
    return agent


def _sac_case(seed: int, batch: int, gamma: float, temperature: float, term_rows, trunc_rows):
    """The agent, its batch, truncation flags, the student's inputs (with their graphs) and the references."""
    agent = _sac_agent(seed, temperature)
    agent.config.gamma = gamma
    gen = torch.Generator().manual_seed(7000 + seed)
    obs, next_obs = torch.randn(batch, 3, generator=gen), torch.randn(batch, 3, generator=gen)
    actions, rewards = torch.rand(batch, 2, generator=gen) * 2 - 1, torch.randn(batch, generator=gen)
    terminated, truncated = torch.zeros(batch), torch.zeros(batch)
    terminated[list(term_rows)], truncated[list(trunc_rows)] = 1.0, 1.0
    data = Batch(obs, actions, rewards, next_obs, terminated)
    torch.manual_seed(8000 + seed)  # the library's a' ~ pi(.|s'), drawn again below with a graph
    next_action, next_logp = agent.next_action(next_obs)
    q_next = agent.critic_target(next_obs, next_action)
    torch.manual_seed(9000 + seed)
    reference_pi, _ = agent.compute_loss_pi(data)
    torch.manual_seed(9000 + seed)  # the same a~ ~ pi(.|s) as the library's
    action, logp = agent.actor(obs)
    q_new = agent.critic(obs, action)
    with torch.no_grad():
        soft_value = q_next.min(0).values - agent.temperature * next_logp
        reference_y = rewards + gamma * (1 - terminated) * soft_value
    inputs = (rewards, terminated, truncated, q_next, next_logp, q_new, logp, gamma, float(agent.temperature))
    return agent, data, inputs, reference_y, reference_pi


def _sac_target_variants(rewards, terminated, truncated, q_next, next_logp, q_new, logp, gamma,
                         temperature) -> dict[str, torch.Tensor]:
    """The target as the usual mistakes compute it, keyed by the hint that names each mistake."""
    q_next, next_logp, logp = q_next.detach(), next_logp.detach(), logp.detach()
    q_min = q_next.min(0).values
    soft = q_min - temperature * next_logp

    def y(value: torch.Tensor, done: torch.Tensor = terminated, discount: float = gamma) -> torch.Tensor:
        return rewards + discount * (1 - done) * value

    return {
        "Your target takes the larger twin; SAC's clipped double-Q takes the minimum, min_i Q'_i(s', a').":
            y(q_next.max(0).values - temperature * next_logp),
        "Your target averages the twins; take their minimum, min_i Q'_i(s', a') (clipped double-Q).":
            y(q_next.mean(0) - temperature * next_logp),
        "Your target uses the first target critic only; take the minimum of both, min_i Q'_i(s', a').":
            y(q_next[0] - temperature * next_logp),
        "Your target bootstraps after a true termination: multiply the bootstrap by (1 - terminated).":
            rewards + gamma * soft,
        "You used truncated as the done flag: a time-limit truncation still bootstraps; only terminated "
        "stops it, (1 - terminated).": y(soft, truncated),
        "You stopped the bootstrap at truncations as well as terminations; a truncation still bootstraps, "
        "only terminated stops it, (1 - terminated).": y(soft, torch.maximum(terminated, truncated)),
        "Your entropy term has the wrong sign: the soft value is min Q' - temperature * log pi(a'|s') "
        "(-log pi is the entropy bonus).": y(q_min + temperature * next_logp),
        "Your target uses log pi(a~|s) of the current state's action; the soft value of s' needs "
        "log pi(a'|s') of the next action (next_log_prob).": y(q_min - temperature * logp),
        "Your target is missing gamma: y = r + gamma (1 - terminated) (min Q' - temperature log pi').":
            y(soft, discount=1.0),
        "Use the gamma argument, not a fixed 0.99.": y(soft, discount=0.99),
        "Your entropy term is missing the temperature: subtract temperature * log pi(a'|s').":
            y(q_min - next_logp),
        "Your target has no entropy term: the soft value is min Q' - temperature * log pi(a'|s').": y(q_min),
    }


def _sac_actor_variants(rewards, terminated, truncated, q_next, next_logp, q_new, logp, gamma,
                        temperature) -> dict[str, torch.Tensor]:
    """The actor loss as the usual mistakes compute it, keyed by the hint that names each mistake."""
    q_next, next_logp, q_new, logp = q_next.detach(), next_logp.detach(), q_new.detach(), logp.detach()
    q_min = q_new.min(0).values
    return {
        "Your actor loss takes the larger twin; use the minimum, min_i Q_i(s, a~), as the target does.":
            (temperature * logp - q_new.max(0).values).mean(),
        "Your actor loss averages the twins; use their minimum, min_i Q_i(s, a~).":
            (temperature * logp - q_new.mean(0)).mean(),
        "Your actor loss uses the first critic only; use the minimum of both, min_i Q_i(s, a~).":
            (temperature * logp - q_new[0]).mean(),
        "Your actor loss has its signs flipped: the actor minimises mean(temperature * log pi(a~|s) - "
        "min Q), which raises Q and the entropy.": (q_min - temperature * logp).mean(),
        "Your actor loss adds Q; it is mean(temperature * log pi(a~|s) - min_i Q_i(s, a~)).":
            (temperature * logp + q_min).mean(),
        "Your actor loss is missing the temperature: mean(temperature * log pi(a~|s) - min Q).":
            (logp - q_min).mean(),
        "Your actor loss uses log pi(a'|s') of the next state; it needs log_prob, log pi(a~|s) of the fresh "
        "action at s.": (temperature * next_logp - q_min).mean(),
        "Your actor loss uses the target critics at s'; it needs the critics at (s, a~), q_new.":
            (temperature * logp - q_next.min(0).values).mean(),
        "Your actor loss is a sum over the batch; it must be the mean.": (temperature * logp - q_min).sum(),
    }


def _sac_problem(fn: Callable) -> None:
    runs = []
    for seed, batch, gamma, temperature, term_rows, trunc_rows, what in SAC_CASES:
        agent, data, inputs, reference_y, reference_pi = _sac_case(seed, batch, gamma, temperature, term_rows,
                                                                   trunc_rows)
        out = _call(fn, *inputs)
        if not isinstance(out, (tuple, list)) or len(out) != 2:
            raise _Hint("Return two things: (target, actor_loss), a (B,) tensor and a scalar.")
        target = _tensor(out[0], "Your target", (batch,))
        actor_loss = _tensor(out[1], "Your actor loss", ())
        runs.append((agent, inputs, target, actor_loss, reference_y, reference_pi, what))
    for agent, inputs, target, _, reference_y, _, what in runs:
        if not _close(target.detach(), reference_y):
            hint = _matching_everywhere([r[2] for r in runs], [_sac_target_variants(*r[1]) for r in runs])
            raise _Hint(hint or f"On {what} your target differs from r + gamma (1 - terminated) "
                                "(min_i Q'_i(s', a') - temperature log pi(a'|s')).")
    for _, _, target, _, _, _, _ in runs:
        if target.requires_grad:
            raise _Hint("Your target has the right value but carries a gradient: compute it under "
                        "torch.no_grad() (or .detach() it); the critics regress onto y, y does not move.")
    for agent, inputs, _, actor_loss, _, reference_pi, what in runs:
        if not _close(actor_loss.detach(), reference_pi.detach()):
            hint = _matching_everywhere([r[3] for r in runs], [_sac_actor_variants(*r[1]) for r in runs])
            raise _Hint(hint or f"On {what} your actor loss is {actor_loss.item():.5f}, the reference "
                                f"{reference_pi.item():.5f}; it is mean(temperature log pi(a~|s) - min_i "
                                "Q_i(s, a~)).")
    for agent, _, _, actor_loss, _, reference_pi, _ in runs:
        if not actor_loss.requires_grad:
            raise _Hint("Your actor loss has the right value but no gradient: do not detach it, use .item(), "
                        "or compute it inside the target's torch.no_grad() block.")
        params = list(agent.actor.parameters())
        got = torch.autograd.grad(actor_loss, params, allow_unused=True, retain_graph=True)
        want = torch.autograd.grad(reference_pi, params, retain_graph=True)
        if any(g is None or not _close(g, w) for g, w in zip(got, want)):
            raise _Hint("Your actor loss has the right value but the wrong gradient for the actor: keep "
                        "log pi and the critics' values of a~ in the graph (no .detach()).")


def check_sac_losses(fn: Callable) -> CheckResult:
    """Check ``fn(rewards, terminated, truncated, q_next, next_log_prob, q_new, log_prob, gamma, temperature)
    -> (target, actor_loss)`` against ``SAC``: its ``compute_loss_pi``, and the target its ``compute_loss_q``
    regresses onto (the tests check that this target is the one ``compute_loss_q`` uses)."""
    return _run("sac_losses", _sac_problem, fn,
                "y = r + gamma (1 - terminated) (min Q' - temp log pi'), detached; the actor minimises "
                "mean(temp log pi - min Q).")


# ---------------------------------------------------------------------------------------------------
# 7. The termination term of a transferred reward


#: (seed, batch, gamma, g(s_a) wanted, terminated rows, truncated rows, what the case is) of
#: ``check_transfer_reward``.
TRANSFER_CASES = (
    (0, 10, 0.99, -0.4, (2, 7), (5, 7),
     "gamma = 0.99, a negative g(s_a), terminations and truncations (row 7 both: a fall on the last step "
     "of the time limit)"),
    (1, 6, 0.9, 0.6, (0,), (3,), "gamma = 0.9 and a positive g(s_a)"),
    (2, 1, 0.99, -0.2, (0,), (), "a batch of one terminated step"),
    (3, 5, 0.99, -0.5, (), (1, 4), "truncations only (no termination)"),
    (4, 8, 0.5, 1.5, (1, 6), (3,), "gamma = 0.5"),
)


def _transfer_reward_of(seed: int, absorbing_value: float, obs_dim: int = 3) -> AIRLReward:
    """An AIRL reward file's ``AIRLReward`` (state-only g, absorbing states, no normaliser), built in memory,
    with g's output bias set so that g(s_a) = ``absorbing_value``."""
    torch.manual_seed(seed)
    config = AIRLDiscriminatorConfig(reward_hidden=(16,), potential_hidden=(16,))
    disc = AIRLDiscriminator(obs_dim + 1, 2, 0.99, config)
    s_a = torch.cat([torch.zeros(1, obs_dim), torch.ones(1, 1)], dim=-1)
    with torch.no_grad():
        last = [m for m in disc.g.modules() if isinstance(m, torch.nn.Linear)][-1]
        last.bias += absorbing_value - disc.g(s_a).squeeze()
    return AIRLReward({
        "version": 2, "env_id": AUGMENT_ENV, "absorbing": True, "obs_dim": obs_dim, "act_dim": 2,
        "state_only": config.state_only, "hidden": list(config.reward_hidden),
        "activation": config.activation,
        "obs_mean": None, "obs_std": None, "obs_clip": None, "gamma": 0.99, "meta": {},
        "state_dict": {k: v.detach().clone() for k, v in disc.g.state_dict().items()}})


def _transfer_variants(g, g_a, terminated, truncated, gamma) -> dict[str, np.ndarray]:
    """The reward as the usual mistakes compute it, keyed by the hint that names each mistake."""
    value = gamma * g_a / (1 - gamma)
    return {
        "Your termination term is missing gamma in its numerator: the absorbing state's rewards start one "
        "step after s_t, sum_{k>=1} gamma^k g(s_a) = gamma g(s_a) / (1 - gamma).":
            g + terminated * g_a / (1 - gamma),
        "Your termination term counts one step of the self-loop; s_a loops forever: sum_{k>=1} gamma^k "
        "g(s_a) = gamma g(s_a) / (1 - gamma).": g + terminated * gamma * g_a,
        "You added the term at truncations too: PPO bootstraps its value at a time limit, so only a true "
        "termination (terminated = 1) gets gamma g(s_a) / (1 - gamma).":
            g + np.maximum(terminated, truncated) * value,
        "You added the term at truncations instead of terminations: only terminated = 1 leads to s_a.":
            g + truncated * value,
        "Your termination term has the wrong sign: the absorbing state's future is ADDED, "
        "+ gamma g(s_a) / (1 - gamma).": g - terminated * value,
        "At a termination the step still earns g(s_t): add the absorbing state's future to it, do not "
        "replace it.": np.where(terminated > 0, value, g),
        "Your term uses g(s_t) of the terminating step; the future after it is the absorbing state's, "
        "gamma g(s_a) / (1 - gamma).": g + terminated * gamma * g / (1 - gamma),
        "Use the gamma argument, not a fixed 0.99.": g + terminated * 0.99 * g_a / 0.01,
        "Your reward is missing g(s_t): r_t = g(s_t) + terminated * gamma g(s_a) / (1 - gamma).":
            terminated * value,
    }


def _transfer_problem(fn: Callable) -> None:
    runs = []
    for seed, batch, gamma, absorbing_value, term_rows, trunc_rows, what in TRANSFER_CASES:
        reward = _transfer_reward_of(seed, absorbing_value)
        obs = np.random.default_rng(7500 + seed).normal(size=(batch, reward.obs_dim)).astype(np.float32)
        terminated, truncated = np.zeros(batch, np.float32), np.zeros(batch, np.float32)
        terminated[list(term_rows)], truncated[list(trunc_rows)] = 1.0, 1.0
        g, g_a = reward(obs), float(reward.absorbing_reward)
        reference = reward(obs, terminated=terminated, gamma=gamma)
        out = _call(fn, g.copy(), g_a, terminated.copy(), truncated.copy(), gamma)
        got = _tensor(out, "Your reward", (batch,)).detach()
        runs.append((got, reference, (g.astype(np.float64), g_a, terminated, truncated, gamma), what))
    for got, reference, _, what in runs:
        if not _close(got, reference):
            hint = _matching_everywhere([r[0] for r in runs], [_transfer_variants(*r[2]) for r in runs])
            raise _Hint(hint or f"On {what} your reward differs from g(s_t) + terminated * gamma g(s_a) / "
                                "(1 - gamma).")


def check_transfer_reward(fn: Callable) -> CheckResult:
    """Check ``fn(g, g_absorbing, terminated, truncated, gamma) -> (B,) rewards`` against ``AIRLReward``."""
    return _run("transfer_reward", _transfer_problem, fn,
                "r_t = g(s_t) + terminated_t * gamma g(s_a) / (1 - gamma): the absorbing state's discounted "
                "future, at true terminations only.")


# ---------------------------------------------------------------------------------------------------
# 8. BipedalWalker's reward of one step
# ---------------------------------------------------------------------------------------------------

#: gymnasium's ``bipedal_walker.py`` constants the reward uses: the world's scale and the motors' torque.
WALKER_SCALE, WALKER_MOTORS_TORQUE = 30.0, 80.0
#: Seeds of the random rollouts ``check_walker_reward`` replays. Box2D is chaotic, so where (and whether) they
#: fall depends on the CPU; the checker also scores a fall of its own making and a step at x < 0.
WALKER_SEEDS = (3, 7)


def _walker_steps(seed: int, steps: int = 400) -> list[tuple]:
    """(hull x, obs, action, hull on the ground, env reward) of each step of a random rollout on normal
    terrain, the reset first (zero action, no reward). The actions reach beyond [-1, 1], as a policy's may."""
    env = make_env("BipedalWalker-v3")
    rng = np.random.default_rng(seed)
    obs, _ = env.reset(seed=seed)
    walker = env.unwrapped
    rows = [(float(walker.hull.position.x), obs, np.zeros(4), False, None)]
    for _ in range(steps):
        action = rng.uniform(-1.5, 1.5, size=4)
        obs, reward, terminated, truncated, _ = env.step(action.astype(np.float32))
        rows.append((float(walker.hull.position.x), obs, action, bool(walker.game_over), float(reward)))
        if terminated or truncated:
            break
    env.close()
    return rows


def _walker_shaping_hint(x: float, angle: float, got: float) -> str:
    """What is wrong with the student's shaping ``got`` of a step at ``x``, hull angle ``angle``."""
    right = 130 * x / WALKER_SCALE - 5.0 * abs(angle)
    variants = {
        "The hull angle term is -5 |angle|: a tilt either way costs.": 130 * x / WALKER_SCALE - 5.0 * angle,
        "The position term is 130 x / SCALE (SCALE = 30).": 130 * x - 5.0 * abs(angle),
        "The shaping has both terms: 130 x / SCALE for progress and -5 |hull angle| (obs[0]) for the tilt.":
            130 * x / WALKER_SCALE,
    }
    return _matching_number(got, variants, 1e-5) or (
        f"The shaping is 130 x / SCALE - 5 |hull angle| (SCALE = 30, the hull angle is obs[0]): at "
        f"x = {x:.3f} and angle {angle:.4f} it is {right:.4f}, got {got:.4f}.")


def _walker_variants(x: float, angle: float, action: np.ndarray, prev: float,
                     touched: bool) -> dict[str, float]:
    """The step's reward as the usual mistakes compute it (with the right shaping), keyed by the hint."""
    shaping = 130 * x / WALKER_SCALE - 5.0 * abs(angle)
    cost = 0.00035 * WALKER_MOTORS_TORQUE * np.clip(np.abs(action), 0, 1).sum()
    fell = touched or x < 0

    def ends(value: float) -> float:
        return -100.0 if fell else value

    return {
        "The reward is the change of the shaping, shaping_t - shaping_(t-1), not the shaping itself.":
            ends(shaping - cost),
        "The torque cost is missing: subtract 0.00035 * MOTORS_TORQUE * clip(|a_i|, 0, 1) for each motor.":
            ends(shaping - prev),
        "Clip |a_i| to [0, 1] in the torque cost: a command beyond 1 gets no more than the full torque.":
            ends(shaping - prev - 0.00035 * WALKER_MOTORS_TORQUE * np.abs(action).sum()),
        "The torque cost is 0.00035 * MOTORS_TORQUE (80) per unit of |a_i|: the factor 80 is missing.":
            ends(shaping - prev - 0.00035 * np.clip(np.abs(action), 0, 1).sum()),
        "The torque cost is paid, not earned: subtract it.": ends(shaping - prev + cost),
        "On a fall the reward is -100 alone: it replaces the step's reward rather than adding to it.":
            shaping - prev - cost - (100.0 if fell else 0.0),
        "The -100 of a fall replaces the torque cost too: set it last, after the cost.":
            -100.0 - cost if fell else shaping - prev - cost,
    }


def _walker_problem(fn: Callable) -> None:
    for seed in WALKER_SEEDS:
        rows = _walker_steps(seed)
        x, obs, action, _, _ = rows[0]
        got = _call(fn, x, obs.copy(), action.copy(), None, False)
        if not (isinstance(got, (tuple, list)) and len(got) == 2):
            raise _Hint(f"Return the pair (reward, shaping), got {type(got).__name__}.")
        reward, prev = (float(v) for v in got)
        if not np.isclose(prev, 130 * x / WALKER_SCALE - 5.0 * abs(float(obs[0])), rtol=1e-5, atol=1e-5):
            raise _Hint(_walker_shaping_hint(x, float(obs[0]), prev))
        if np.isclose(reward, prev, rtol=1e-5, atol=1e-5):  # the shaping itself, or None read as 0?
            x1, obs1, action1, touched1, paid = rows[1]
            first, _ = (float(v) for v in _call(fn, x1, obs1.copy(), action1.copy(), prev, touched1))
            if np.isclose(first, paid, rtol=1e-5, atol=1e-5):
                raise _Hint("Right after reset (prev_shaping None) there is no change of shaping yet: the "
                            "reset step earns 0, not the shaping itself (None is not a shaping of 0).")
            raise _Hint("The reward is the change of the shaping, shaping_t - shaping_(t-1), not the shaping "
                        "itself.")
        if not np.isclose(reward, 0.0, atol=1e-9):
            raise _Hint("Right after reset (prev_shaping None) there is no change of shaping yet: the reset "
                        "step's zero action earns 0.")
        for x, obs, action, touched, env_reward in rows[1:]:
            got = _call(fn, x, obs.copy(), action.copy(), prev, touched)
            reward, shaping = (float(v) for v in got)
            angle = float(obs[0])
            if not np.isclose(shaping, 130 * x / WALKER_SCALE - 5.0 * abs(angle), rtol=1e-5, atol=1e-5):
                raise _Hint(_walker_shaping_hint(x, angle, shaping))
            if not np.isclose(reward, env_reward, rtol=1e-5, atol=1e-5):
                hint = _matching_number(reward, _walker_variants(x, angle, action, prev, touched), 1e-5)
                if hint:
                    raise _Hint(hint)
                ground = " and the hull on the ground" if touched else ""
                raise _Hint(f"On a step at x = {x:.3f}, hull angle {angle:.4f}, action "
                            f"{np.round(action, 2).tolist()}{ground}, the environment paid {env_reward:.4f}, "
                            f"your function {reward:.4f}.")
            prev = shaping
    # a fall at a known state, whatever the rollouts above did on this CPU (Box2D is chaotic)
    obs, action = np.zeros(24, np.float32), np.full(4, 0.5)
    reward, _ = (float(v) for v in _call(fn, 12.0, obs, action, 51.0, True))
    if reward != -100.0:
        raise _Hint(_matching_number(reward, _walker_variants(12.0, 0.0, action, 51.0, True), 1e-5)
                    or f"A step whose hull touches the ground ends the episode with -100, got {reward:.4f}.")
    reward, _ = (float(v) for v in _call(fn, -0.5, obs, np.zeros(4), 0.0, False))
    if reward != -100.0:
        raise _Hint("Walking off the course backwards (x < 0) also ends the episode with -100, as a fall "
                    "does.")


def check_walker_reward(fn: Callable) -> CheckResult:
    """Check ``fn(x, obs, action, prev_shaping, hull_touched) -> (reward, shaping)`` against
    BipedalWalker-v3's own rewards, step by step along two random rollouts, then on a fall and a step at x < 0
    of its own."""
    return _run("walker_reward", _walker_problem, fn,
                "r_t = Phi_t - Phi_(t-1) - 0.00035 * 80 * sum_i min(|a_i|, 1), with "
                "Phi = 130 x / 30 - 5 |hull angle|, and -100 instead when the hull touches the ground or "
                "x < 0.")


# ---------------------------------------------------------------------------------------------------
# 9. A bootstrap interval of the mean over run seeds
# ---------------------------------------------------------------------------------------------------

#: (values, confidence) of ``check_bootstrap_interval``: 3 to 5 seeds, as the published tables have.
BOOTSTRAP_CASES = (
    ((-80.5, -106.2, -95.0, -60.3, -101.1), 0.95), ((250.1, 30.5, 280.2, 120.0), 0.95),
    ((12.0, 15.0, 40.0, 11.0), 0.9), ((-20.0, 300.0, 310.0), 0.95),
)
#: How far (in probability) an interval's end may sit from its quantile of the exact bootstrap distribution:
#: the Monte Carlo error of a few thousand resamples, far below what any of the named mistakes moves it.
BOOTSTRAP_SLACK = 0.01


def _resamples(values: np.ndarray) -> np.ndarray:
    """Every equally likely bootstrap resample of ``values``: all n**n index tuples (with replacement)."""
    n = len(values)
    index = np.stack(np.meshgrid(*[np.arange(n)] * n, indexing="ij"), -1).reshape(-1, n)
    return values[index]


def _is_quantile(x: float, statistics: np.ndarray, q: float) -> bool:
    """Whether ``x`` is the ``q`` quantile of the equally likely ``statistics`` (within BOOTSTRAP_SLACK)."""
    return (np.mean(statistics < x - 1e-9) <= q + BOOTSTRAP_SLACK
            and np.mean(statistics <= x + 1e-9) >= q - BOOTSTRAP_SLACK)


def _bootstrap_hint(low: float, high: float, values: np.ndarray, confidence: float) -> str | None:
    """What is wrong with (low, high) as the percentile-bootstrap interval of the mean of ``values``, if
    anything (None)."""
    resamples, tail = _resamples(values), (1 - confidence) / 2
    means, medians = resamples.mean(axis=1), np.median(resamples, axis=1)
    if _is_quantile(low, means, tail) and _is_quantile(high, means, 1 - tail):
        return None
    mean, n = values.mean(), len(values)
    named = {
        "Every resample has the same mean: draw the resample's indices with replacement "
        "(rng.integers(0, n, size=n)), not as a permutation.": (mean, mean),
        "That is the normal approximation mean +- 1.96 std / sqrt(n); the percentile bootstrap takes the "
        "percentiles of the resampled means instead.":
            (mean - 1.96 * values.std(ddof=1) / np.sqrt(n), mean + 1.96 * values.std(ddof=1) / np.sqrt(n)),
        "That is the normal approximation mean +- 1.96 std / sqrt(n) (with the population std); the "
        "percentile bootstrap takes the percentiles of the resampled means instead.":
            (mean - 1.96 * values.std() / np.sqrt(n), mean + 1.96 * values.std() / np.sqrt(n)),
        "Those are percentiles of the values themselves: take them of the resamples' means.":
            tuple(np.percentile(values, [100 * tail, 100 * (1 - tail)])),
    }
    for hint, (a, b) in named.items():
        if np.isclose(low, a, rtol=1e-6, atol=1e-6) and np.isclose(high, b, rtol=1e-6, atol=1e-6):
            return hint
    if low > high:
        return "The interval's low end is above its high end."
    if confidence != 0.95 and _is_quantile(low, means, 0.025) and _is_quantile(high, means, 0.975):
        return (f"Those are the 2.5th and 97.5th percentiles whatever the confidence: use the confidence "
                f"argument (here {confidence:g}), each tail holds (1 - confidence) / 2.")
    if _is_quantile(low, means, confidence / 2) and _is_quantile(high, means, 1 - confidence / 2):
        return ("Each tail holds (1 - confidence) / 2, not confidence / 2: the interval runs from the "
                f"{100 * tail:g}th to the {100 * (1 - tail):g}th percentile.")
    if _is_quantile(low, means, 1 - confidence) and _is_quantile(high, means, confidence):
        return (f"Those ends leave {1 - confidence:.0%} in each tail: each tail holds (1 - confidence) / 2, "
                f"so a {confidence:.0%} interval runs from the {100 * tail:g}th to the "
                f"{100 * (1 - tail):g}th percentile.")
    if (_is_quantile(low, medians, tail) and _is_quantile(high, medians, 1 - tail)
            and not (_is_quantile(low, means, 0.025) and _is_quantile(high, means, 0.975))):
        return "Those are percentiles of the resamples' medians: take the mean of each resample."
    return (f"For the values {values.tolist()} the {confidence:.0%} interval is about "
            f"[{np.quantile(means, tail):.1f}, {np.quantile(means, 1 - tail):.1f}], "
            f"got [{low:.1f}, {high:.1f}].")


def _bootstrap_problem(fn: Callable) -> None:
    for values, confidence in BOOTSTRAP_CASES:
        kwargs = {} if confidence == 0.95 else {"confidence": confidence}
        got = _call(fn, list(values), np.random.default_rng(1), **kwargs)
        if not (isinstance(got, (tuple, list, np.ndarray)) and len(got) == 2):
            raise _Hint(f"Return the pair (low, high), got {type(got).__name__}.")
        low, high = (float(v) for v in got)
        if not (np.isfinite(low) and np.isfinite(high)):
            raise _Hint("The interval's ends should be finite numbers.")
        hint = _bootstrap_hint(low, high, np.asarray(values, dtype=np.float64), confidence)
        if hint is not None:
            raise _Hint(hint)
    # a few resamples make the ends vary from draw to draw: the same rng seed must still give the same ends
    values = BOOTSTRAP_CASES[0][0]
    first, second, other = ([float(v) for v in _call(fn, list(values), np.random.default_rng(seed),
                                                     n_resamples=40)] for seed in (2, 2, 3))
    if first != second:
        raise _Hint("The same rng gave another interval: draw every resample from the rng you are given, "
                    "not from np.random's global state.")
    if first == other:
        raise _Hint("Two rngs of other seeds gave the same interval from 40 resamples: draw every resample "
                    "from the rng you are given, not from a generator of your own.")
    same = [float(v) for v in _call(fn, [5.0, 5.0, 5.0], np.random.default_rng(0))]
    if not np.allclose(same, [5.0, 5.0]):
        raise _Hint(f"Three equal values have the interval [5, 5] (every resample's mean is 5), got {same}.")


def check_bootstrap_interval(fn: Callable) -> CheckResult:
    """Check ``fn(values, rng, n_resamples=10_000, confidence=0.95) -> (low, high)``, the percentile-bootstrap
    interval of a mean over run seeds, against the exact bootstrap distribution (every resample of 3-5
    values)."""
    return _run("bootstrap_interval", _bootstrap_problem, fn,
                "Resample the seeds with replacement and take the percentiles of the resamples' means: the "
                "interval `dacairl.lab.stats.summarize` gives every table cell.")


# ---------------------------------------------------------------------------------------------------
# 10. What AIRL's shaping term h adds to a return
# ---------------------------------------------------------------------------------------------------

#: (seed, steps T, gamma, last step a true termination) of the trajectories ``check_shaping_gap`` scores.
SHAPING_CASES = ((0, 12, 0.99, False), (1, 12, 0.99, True), (2, 1, 0.9, False), (3, 30, 0.9, True),
                 (4, 7, 0.5, False), (5, 1, 0.99, True))


def _shaping_case(seed: int, steps: int, gamma: float, terminated: bool) -> tuple[float, float, float]:
    """(h(s_0), h(s_T), the return of f minus the return of g) on a random trajectory of ``steps`` steps,
    f and g from ``AIRLDiscriminator`` (the library's f = g + gamma (1 - terminated) h(s') - h(s))."""
    torch.manual_seed(seed)
    config = AIRLDiscriminatorConfig(reward_hidden=(16,), potential_hidden=(16,))
    disc = AIRLDiscriminator(3, 2, gamma, config)
    with torch.no_grad():
        h_last = [m for m in disc.h.modules() if isinstance(m, torch.nn.Linear)][-1]
        h_last.bias += 2.0  # an h far from 0 at both ends, so that every mistake shows
        states = torch.randn(steps + 1, 3, generator=torch.Generator().manual_seed(4000 + seed))
        done = torch.zeros(steps)
        done[-1] = float(terminated)
        batch = DiscBatch(states[:-1], torch.zeros(steps, 2), states[1:], done)
        discount = gamma ** torch.arange(steps, dtype=torch.float64)
        gap = float((discount * (disc.f(batch) - disc.reward_test(states[:-1])).double()).sum())
        h = disc.h(states).squeeze(-1).double()
    return float(h[0]), float(h[-1]), gap


def _shaping_variants(h0: float, h_end: float, gamma: float, steps: int,
                      terminated: bool) -> dict[str, float]:
    """The gap as the usual mistakes compute it, keyed by the hint that names each."""
    end = 0.0 if terminated else 1.0
    return {
        "The sign is flipped: f - g sums gamma^t (gamma h(s_(t+1)) - h(s_t)), which telescopes to "
        "gamma^T h(s_T) - h(s_0).": -(end * gamma ** steps * h_end - h0),
        "The end term is gamma^T h(s_T), T steps after s_0: each step's gamma h(s_(t+1)) is discounted by "
        "gamma^t, so the last one by gamma^(T-1) * gamma.": end * gamma ** (steps - 1) * h_end - h0,
        "The end state's h is discounted: gamma^T h(s_T), not h(s_T).": end * h_end - h0,
        "At a true termination h(s_T) is dropped ((1 - terminated) in f): the gap is -h(s_0) alone.":
            gamma ** steps * h_end - h0,
        "Only a true termination drops h(s_T): a trajectory cut by a time limit keeps gamma^T h(s_T).":
            -h0,
        "h(s_0) is not discounted: it enters at t = 0 with gamma^0 = 1.":
            end * gamma ** steps * h_end - gamma * h0,
    }


def _shaping_problem(fn: Callable) -> None:
    for seed, steps, gamma, terminated in SHAPING_CASES:
        h0, h_end, gap = _shaping_case(seed, steps, gamma, terminated)
        got = _call(fn, h0, h_end, gamma, steps, terminated)
        try:
            got = float(got)
        except (TypeError, ValueError):
            raise _Hint(f"Return one number, the gap, got {type(got).__name__}.") from None
        if np.isclose(got, gap, rtol=1e-6, atol=1e-6):
            continue
        hint = _matching_number(got, _shaping_variants(h0, h_end, gamma, steps, terminated), 1e-6)
        if hint:
            raise _Hint(hint)
        where = "ends in a true termination" if terminated else "is cut by the time limit"
        raise _Hint(f"On a trajectory of {steps} steps (gamma = {gamma}) that {where}, with "
                    f"h(s_0) = {h0:.3f} and h(s_T) = {h_end:.3f}, the return of f minus that of g is "
                    f"{gap:.4f}, "
                    f"got {got:.4f}.")


def check_shaping_gap(fn: Callable) -> CheckResult:
    """Check ``fn(h_start, h_end, gamma, steps, terminated) -> float``: the discounted return of AIRL's f
    minus that of g over a trajectory, in closed form, against the sum over ``AIRLDiscriminator``'s f and
    g."""
    return _run("shaping_gap", _shaping_problem, fn,
                "The shaping terms telescope: gamma^T (1 - terminated) h(s_T) - h(s_0). Only the two ends "
                "count: h of every state in between cancels.")


#: Every checker by the name of the exercise it checks (the function the student completes).
CHECKERS: dict[str, Callable[[Callable], CheckResult]] = {
    "dac_discriminator_loss": check_dac_discriminator_loss,
    "wrap_absorbing": check_wrap_absorbing,
    "airl_discriminator": check_airl_discriminator,
    "mixed_actor_loss": check_mixed_actor_loss,
    "augmented_set": check_augmented_set,
    "sac_losses": check_sac_losses,
    "transfer_reward": check_transfer_reward,
    "walker_reward": check_walker_reward,
    "bootstrap_interval": check_bootstrap_interval,
    "shaping_gap": check_shaping_gap,
}

__all__ = ["CHECKERS", "CheckResult", "check_airl_discriminator", "check_augmented_set",
           "check_bootstrap_interval", "check_dac_discriminator_loss", "check_mixed_actor_loss",
           "check_sac_losses", "check_shaping_gap", "check_transfer_reward", "check_walker_reward",
           "check_wrap_absorbing"]
