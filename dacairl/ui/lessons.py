"""Per-lesson controls: one idea of a lab each, on a toy problem small enough to redraw as a slider moves.

A paper-scale run answers "what does lambda / the absorbing state / alpha do?" in hours; these answer it
in well under a second, exactly, on problems a student can check by hand:

| control | lesson | the toy |
|---|---|---|
| ``gradient_penalty_control()`` | DAC's gradient penalty | two 2-D Gaussian blobs (expert vs policy), the library's ``DACDiscriminator`` trained a few hundred steps with lambda = 0 and the chosen lambda; its decision surface and input-gradient norm |
| ``absorbing_control()`` | absorbing states | a chain MDP (walk on, or fall), exact value iteration: terminal values and which action wins, with and without the absorbing state, as a constant shift of the learned reward moves |
| ``alpha_control()`` | DAC-regulated AIRL's loss | SAC's actor loss against two fixed critics, Q_DAC and Q_AIRL, on one fixed batch of reparameterised samples: alpha L_DAC, (1 - alpha) L_AIRL, their sum, and the gradient's direction |

Each returns a ``LessonControl`` (an ``ipywidgets.VBox``): its slider or checkbox redraws the figure on
every change (a bare matplotlib ``Figure``, fixed size, no pyplot state), results are cached per control
value, and ``last_redraw_s`` says how long the last redraw took. The computations are plain functions
(``train_toy_discriminator``, ``chain_values``, ``mixed_actor_losses``) that the labs and tests call too.
"""

from __future__ import annotations

import html
import io
import math
import time
from dataclasses import dataclass
from functools import lru_cache
from typing import Any, Callable

import ipywidgets as widgets
import numpy as np
import torch
from matplotlib.figure import Figure

from dacairl.algorithms.discriminators import DACDiscriminator, DACDiscriminatorConfig, DiscBatch, mlp_input_gradient


class LessonControl(widgets.VBox):
    """A control (slider, checkbox ...), a caption and a figure redrawn by ``draw(values) -> (png, caption)``.

    ``controls`` maps names to widgets; every change of one calls ``redraw``. Errors are shown in the caption
    (an ipywidgets callback's exception is otherwise lost in the kernel log).
    """

    def __init__(self, title: str, controls: dict[str, widgets.Widget],
                 draw: Callable[[dict[str, Any]], tuple[bytes, str]]):
        self.controls = controls
        self._draw = draw
        self.figure = widgets.Image(format="png")
        self.caption = widgets.HTML()
        self.last_redraw_s: float | None = None
        #: CPU time of this process in the last redraw (what it takes on an idle machine).
        self.last_redraw_cpu_s: float | None = None
        super().__init__([widgets.HTML(f"<b>{html.escape(title)}</b>"),
                          widgets.HBox(list(controls.values()), layout=widgets.Layout(flex_flow="row wrap")),
                          self.figure, self.caption])
        for control in controls.values():
            control.observe(lambda _change: self.redraw(), names="value")
        self.redraw()

    def values(self) -> dict[str, Any]:
        return {name: w.value for name, w in self.controls.items()}

    def redraw(self) -> None:
        t0, cpu0 = time.perf_counter(), time.process_time()
        try:
            self.figure.value, caption = self._draw(self.values())
            self.caption.value = html.escape(caption)
        except Exception as exc:  # shown to the student, not lost in the kernel log
            self.caption.value = f"<span style='color:#b00'>{html.escape(type(exc).__name__)}: {html.escape(str(exc))}</span>"
        self.last_redraw_s = time.perf_counter() - t0
        self.last_redraw_cpu_s = time.process_time() - cpu0


def _png(fig: Figure) -> bytes:
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=72)
    return buf.getvalue()


# ------------------------------------------------------------------------------------------------
# The gradient penalty on a 2-D toy problem
# ------------------------------------------------------------------------------------------------

#: The toy's expert and policy blob centres in the (s, a) plane, their spread, and samples per blob.
EXPERT_CENTRE, POLICY_CENTRE, BLOB_STD, BLOB_SAMPLES = (1.0, 0.5), (-1.0, -0.5), 0.35, 128
#: The penalty weights the slider offers (DAC uses lambda = 10).
PENALTY_WEIGHTS: tuple[float, ...] = (0.0, 0.1, 1.0, 10.0, 100.0)
#: The square of the plane the decision surface is drawn on, and its resolution.
PLANE, PLANE_POINTS = 2.5, 61


@dataclass(frozen=True)
class ToyDiscriminator:
    """A discriminator trained on the two blobs, evaluated on the plane ``[-PLANE, PLANE]^2``."""

    grad_penalty: float
    """lambda it was trained with."""
    expert: np.ndarray
    """Expert samples, (BLOB_SAMPLES, 2)."""
    policy: np.ndarray
    """Policy samples, (BLOB_SAMPLES, 2)."""
    axis: np.ndarray
    """Coordinates of the plane's grid along each axis, (PLANE_POINTS,)."""
    prob: np.ndarray
    """D = sigmoid(logit) on the grid, (PLANE_POINTS, PLANE_POINTS), rows along a, columns along s."""
    grad_norm: np.ndarray
    """||d logit / d (s, a)|| on the grid, same shape."""
    expert_acc: float
    """Share of expert samples with D > 1/2 after training."""
    policy_acc: float
    """Share of policy samples with D < 1/2 after training."""


def toy_blobs(seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """The toy's expert and policy samples: two isotropic Gaussian blobs (float32)."""
    rng = np.random.default_rng(seed)
    draw = lambda centre: (np.asarray(centre) + BLOB_STD * rng.standard_normal((BLOB_SAMPLES, 2))).astype(np.float32)
    return draw(EXPERT_CENTRE), draw(POLICY_CENTRE)


@lru_cache(maxsize=16)
def train_toy_discriminator(grad_penalty: float, steps: int = 200, seed: int = 0, lr: float = 3e-3,
                            hidden: tuple[int, ...] = (32, 32)) -> ToyDiscriminator:
    """The library's ``DACDiscriminator`` (s and a one feature each) trained ``steps`` full-batch Adam steps on
    the blobs, with penalty weight ``grad_penalty``; deterministic in ``seed``, the global torch RNG untouched.

    Cached per argument (a slider's value computes once). A few tenths of a second on one core.
    """
    expert, policy = toy_blobs(seed)
    zeros = torch.zeros(BLOB_SAMPLES)
    batch = lambda x: DiscBatch(torch.from_numpy(x[:, :1]), torch.from_numpy(x[:, 1:]), torch.from_numpy(x[:, :1]),
                                zeros)
    expert_b, policy_b = batch(expert), batch(policy)
    generator = torch.Generator().manual_seed(seed)
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        disc = DACDiscriminator(1, 1, DACDiscriminatorConfig(hidden=hidden, lr=lr, grad_penalty=float(grad_penalty)))
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # tiny tensors: a second thread only waits (several times slower on a busy machine)
    try:
        for _ in range(steps):
            disc.train_step(expert_b, policy_b, generator)
    finally:
        torch.set_num_threads(threads)
    axis = np.linspace(-PLANE, PLANE, PLANE_POINTS, dtype=np.float32)
    s, a = np.meshgrid(axis, axis)
    grid = torch.from_numpy(np.stack([s.ravel(), a.ravel()], axis=1))
    with torch.no_grad():
        prob = torch.sigmoid(disc.score(grid)).numpy().reshape(s.shape)
        grad = mlp_input_gradient(disc.net, grid).norm(dim=-1).numpy().reshape(s.shape)
        acc_e = float((disc.score(torch.from_numpy(expert)) > 0).float().mean())
        acc_p = float((disc.score(torch.from_numpy(policy)) < 0).float().mean())
    return ToyDiscriminator(float(grad_penalty), expert, policy, axis, prob, grad, acc_e, acc_p)


def _draw_surface(ax, toy: ToyDiscriminator, title: str):
    levels = np.linspace(0.0, 1.0, 11)
    contour = ax.contourf(toy.axis, toy.axis, toy.prob, levels=levels, cmap="RdBu_r", alpha=0.8)
    ax.contour(toy.axis, toy.axis, toy.prob, levels=[0.5], colors="k", linewidths=1)
    ax.scatter(*toy.expert.T, s=4, c="C3", label="expert")
    ax.scatter(*toy.policy.T, s=4, c="C0", label="policy")
    ax.set_title(f"{title}\nmax ||grad logit|| on the plane: {toy.grad_norm.max():.1f}", fontsize=9)
    ax.set_xlabel("s")
    ax.set_ylabel("a")
    ax.legend(loc="lower right", fontsize=7)
    return contour


def gradient_penalty_png(grad_penalty: float) -> tuple[bytes, str]:
    """Decision surfaces D(s, a) without the penalty and with ``grad_penalty``, side by side, and a caption."""
    off, on = train_toy_discriminator(0.0), train_toy_discriminator(float(grad_penalty))
    fig = Figure(figsize=(9, 3.8))
    ax_off, ax_on, ax_bar = fig.subplots(1, 3, width_ratios=(1, 1, 0.05))
    _draw_surface(ax_off, off, "without the penalty (lambda 0)")
    contour = _draw_surface(ax_on, on, f"lambda {grad_penalty:g}")
    fig.colorbar(contour, cax=ax_bar, label="D(s, a) = P(expert)")
    caption = (f"Both discriminators separate the blobs (expert / policy accuracy {off.expert_acc:.0%} / "
               f"{off.policy_acc:.0%} without, {on.expert_acc:.0%} / {on.policy_acc:.0%} with lambda "
               f"{grad_penalty:g}). The reward is the logit, so its slope is the input gradient: at most "
               f"{off.grad_norm.max():.1f} without the penalty, {on.grad_norm.max():.1f} with it. The penalty keeps the "
               f"slope near 1 between the blobs, so the policy gets a useful reward on its way to the expert.")
    return _png(fig), caption


def gradient_penalty_control(value: float = 10.0) -> LessonControl:
    """The gradient-penalty lesson: a lambda slider and the two decision surfaces."""
    slider = widgets.SelectionSlider(options=list(PENALTY_WEIGHTS), value=value, description="lambda",
                                     continuous_update=False)
    return LessonControl("DAC's gradient penalty on a 2-D toy problem", {"lambda": slider},
                         lambda v: gradient_penalty_png(v["lambda"]))


# ------------------------------------------------------------------------------------------------
# Absorbing states on a chain MDP
# ------------------------------------------------------------------------------------------------

#: Chain actions: walk on (to the next state; from the last one, over the finish line), or fall.
WALK, FALL = 0, 1


@dataclass(frozen=True)
class ChainValues:
    """Exact values of the chain MDP under a learned reward (``chain_values``)."""

    q: np.ndarray
    """Q(s, a), (n_states, 2), columns WALK and FALL."""
    v: np.ndarray
    """V(s) = max_a Q(s, a), (n_states,)."""
    terminal_value: float
    """The value the learner gives what follows a true termination: 0 without the absorbing state, the
    absorbing state's own value (r_absorbing + shift) / (1 - gamma) with it."""
    greedy: np.ndarray
    """The greedy action in each state (WALK on ties)."""
    iterations: int
    """Sweeps value iteration took."""


def chain_values(n_states: int = 8, gamma: float = 0.95, shift: float = 0.0, absorbing: bool = True,
                 r_walk: float = 0.5, r_fall: float = -1.0, r_absorbing: float = -1.0,
                 tol: float = 1e-10) -> ChainValues:
    """Value iteration on the chain: states 0 .. n-1; WALK goes to s + 1, and from the last state over the finish
    line; FALL ends the episode. Falling and finishing are true terminations; a time limit is not part of the
    MDP (the learner bootstraps through a truncation), so it changes no value.

    The rewards are a learned reward plus a constant ``shift`` (an adversarial reward such as -log(1 - D) is
    positive everywhere, log D negative everywhere): ``r_walk + shift`` per step walked, ``r_fall + shift`` for
    the fall. Without the absorbing state nothing follows a termination (value 0); with it, a termination
    leads to s_a, which loops to itself with reward ``r_absorbing + shift``, learned like any other reward.
    """
    if not 0 <= gamma < 1:
        raise ValueError(f"gamma must be in [0, 1), got {gamma}")
    if n_states < 1:
        raise ValueError(f"n_states must be >= 1, got {n_states}")
    terminal = (r_absorbing + shift) / (1.0 - gamma) if absorbing else 0.0
    v = np.zeros(n_states)
    for sweep in range(1, 100_000):
        after_walk = np.append(v[1:], terminal)  # the last state walks over the finish line
        q = np.stack([r_walk + shift + gamma * after_walk, np.full(n_states, r_fall + shift + gamma * terminal)], 1)
        new = q.max(axis=1)
        if np.max(np.abs(new - v)) < tol:
            v = new
            break
        v = new
    greedy = np.where(q[:, WALK] >= q[:, FALL], WALK, FALL)
    return ChainValues(q, v, float(terminal), greedy, sweep)


def chain_episode(values: ChainValues, time_limit: int) -> tuple[str, int]:
    """How the greedy policy's episode from state 0 ends (an episode ends by termination or truncation) and
    its length: ('fell', 1), ('finished', n) or ('time limit', time_limit)."""
    n = len(values.v)
    for t in range(time_limit):
        if values.greedy[t if t < n else n - 1] == FALL:
            return "fell", t + 1
        if t + 1 == n:
            return "finished", n
    return "time limit", time_limit


#: The reward shifts the absorbing lesson's slider offers and its bias curves span.
SHIFTS = np.round(np.arange(-3.0, 3.01, 0.25), 2)


def absorbing_png(shift: float, absorbing: bool, n_states: int = 8, time_limit: int = 5,
                  gamma: float = 0.95) -> tuple[bytes, str]:
    """Values along the chain at ``shift`` (with or without the absorbing state), and Q(0, walk) - Q(0, fall)
    against the shift for both: the survival and termination biases."""
    chosen = chain_values(n_states, gamma, shift, absorbing)
    other = chain_values(n_states, gamma, shift, not absorbing)
    fig = Figure(figsize=(10, 3.6))
    ax_v, ax_m = fig.subplots(1, 2)
    states = np.arange(n_states)
    for vals, name, style in ((chosen, "absorbing" if absorbing else "no absorbing", "-"),
                              (other, "absorbing" if not absorbing else "no absorbing", ":")):
        ax_v.plot(states, vals.q[:, WALK], style, marker="o", color="C2", label=f"Q(s, walk), {name}")
        ax_v.plot(states, vals.q[:, FALL], style, marker="x", color="C3", label=f"Q(s, fall), {name}")
        ax_v.axhline(vals.terminal_value, color="gray", linestyle=style, linewidth=1,
                     label=f"after a termination, {name}: {vals.terminal_value:.1f}")
    ax_v.set_xlabel("chain state s (the finish is after the last)")
    ax_v.set_ylabel("value")
    ax_v.set_title(f"reward shift {shift:+g}", fontsize=9)
    ax_v.legend(fontsize=6, loc="best")
    for flag, color in ((False, "C1"), (True, "C0")):
        margin = [chain_values(n_states, gamma, b, flag).q[0] for b in SHIFTS]
        ax_m.plot(SHIFTS, [q[WALK] - q[FALL] for q in margin], color=color,
                  label="absorbing state" if flag else "no absorbing state (terminal value 0)")
    ax_m.axhline(0, color="k", linewidth=0.8)
    ax_m.axvline(shift, color="gray", linestyle="--", linewidth=1)
    ax_m.set_xlabel("constant added to every reward")
    ax_m.set_ylabel("Q(0, walk) - Q(0, fall)")
    ax_m.set_title("> 0: walking wins; < 0: falling wins", fontsize=9)
    ax_m.legend(fontsize=7)
    ending, length = chain_episode(chosen, time_limit)
    episode = {"fell": f"falls at step {length} (a termination)",
               "finished": f"walks over the finish line at step {length} (a termination)",
               "time limit": f"walks until the time limit of {time_limit} steps (a truncation: the learner "
                             f"bootstraps through it, so no value changes)"}[ending]
    caption = (f"{'With' if absorbing else 'Without'} the absorbing state, at a reward shift of {shift:+g}, the "
               f"greedy policy {episode}. With no absorbing state a termination is worth 0 whatever the reward, "
               f"so a shift that makes every reward negative makes falling best (termination bias) and one that makes every "
               f"reward positive makes living long best (survival bias); with it, the shift moves every value "
               f"alike and the choice stays the reward's.")
    return _png(fig), caption


def absorbing_control(shift: float = -2.0, absorbing: bool = False) -> LessonControl:
    """The absorbing-state lesson: a reward-shift slider and an absorbing on/off checkbox."""
    slider = widgets.SelectionSlider(options=[float(b) for b in SHIFTS], value=float(shift),
                                     description="reward shift", continuous_update=False)
    box = widgets.Checkbox(value=absorbing, description="absorbing state")
    return LessonControl("Absorbing states on a chain MDP", {"shift": slider, "absorbing": box},
                         lambda v: absorbing_png(v["shift"], v["absorbing"]))


# ------------------------------------------------------------------------------------------------
# alpha: the two actor losses of DAC-regulated AIRL
# ------------------------------------------------------------------------------------------------

#: The toy's two critics of a 1-D action: Q_X(a) = -curvature (a - best)^2 (DAC's and AIRL's best actions differ).
Q_DAC_BEST, Q_DAC_CURVATURE = 0.5, 4.0
Q_AIRL_BEST, Q_AIRL_CURVATURE = -0.3, 2.0
#: Entropy temperatures of the two halves: SAC's tuned temperature (a typical value) and AIRL's fixed 1.
TEMP_DAC, TEMP_AIRL = 0.1, 1.0
#: The policy's pre-squash standard deviation, the batch of reparameterisation noise, and its seed.
POLICY_STD, SAMPLES, NOISE_SEED = 0.5, 256, 0
#: The pre-squash means the loss is drawn over, and the current policy's mean (where the gradient is taken).
MEANS = np.linspace(-1.5, 1.5, 121)
CURRENT_MEAN = 0.0


def _noise() -> torch.Tensor:
    return torch.randn(SAMPLES, generator=torch.Generator().manual_seed(NOISE_SEED), dtype=torch.float64)


def _squashed_sample(mean: torch.Tensor, eps: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """SAC's reparameterised tanh-Gaussian sample a = tanh(mean + std eps) and its log pi(a), per sample
    (the tanh correction in its stable form 2 (log 2 - u - softplus(-2u)), as Spinning Up's ``sac/core.py``)."""
    u = mean.unsqueeze(-1) + POLICY_STD * eps
    logp = (-0.5 * eps ** 2 - math.log(POLICY_STD) - 0.5 * math.log(2 * math.pi)
            - 2.0 * (math.log(2.0) - u - torch.nn.functional.softplus(-2.0 * u)))
    return torch.tanh(u), logp


def _q(a: torch.Tensor, best: float, curvature: float) -> torch.Tensor:
    return -curvature * (a - best) ** 2


def mixed_actor_losses(alpha: float, means: np.ndarray = MEANS) -> dict[str, np.ndarray]:
    """The two halves of DAC-regulated AIRL's actor loss for policies of pre-squash mean ``means``.

    With ONE batch of reparameterised samples a~ for both terms (as ``MixedSAC.compute_loss_pi``):
    ``L_DAC = mean(TEMP_DAC log pi(a~) - Q_DAC(a~))``, ``L_AIRL = mean(TEMP_AIRL log pi(a~) - Q_AIRL(a~))`` and
    the loss ``alpha L_DAC + (1 - alpha) L_AIRL``. Returns the arrays ``dac``, ``airl``, ``weighted_dac``,
    ``weighted_airl``, ``total`` over ``means``, and the scalars ``gradient`` (d total / d mean at
    ``CURRENT_MEAN``) and ``best_mean`` (the mean that minimises ``total`` on ``means``).
    """
    if not 0.0 <= alpha <= 1.0:
        raise ValueError(f"alpha must be in [0, 1], got {alpha}")
    eps = _noise()

    def losses(mean: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        a, logp = _squashed_sample(mean, eps)
        dac = (TEMP_DAC * logp - _q(a, Q_DAC_BEST, Q_DAC_CURVATURE)).mean(-1)
        airl = (TEMP_AIRL * logp - _q(a, Q_AIRL_BEST, Q_AIRL_CURVATURE)).mean(-1)
        return dac, airl

    dac, airl = (x.numpy() for x in losses(torch.as_tensor(means, dtype=torch.float64)))
    total = alpha * dac + (1.0 - alpha) * airl
    current = torch.tensor([CURRENT_MEAN], dtype=torch.float64, requires_grad=True)
    dac_0, airl_0 = losses(current)
    (gradient,) = torch.autograd.grad((alpha * dac_0 + (1.0 - alpha) * airl_0).sum(), current)
    return {"dac": dac, "airl": airl, "weighted_dac": alpha * dac, "weighted_airl": (1.0 - alpha) * airl,
            "total": total, "gradient": float(gradient), "best_mean": float(np.asarray(means)[np.argmin(total)])}


def alpha_png(alpha: float) -> tuple[bytes, str]:
    """The weighted halves and their sum over the policy's mean, the gradient at the current policy, and the
    two critics over the action with the action the mixed loss prefers."""
    out = mixed_actor_losses(alpha)
    fig = Figure(figsize=(10, 3.6))
    ax_l, ax_q = fig.subplots(1, 2)
    ax_l.plot(MEANS, out["weighted_dac"], color="C0", label=f"alpha L_DAC (alpha {alpha:g})")
    ax_l.plot(MEANS, out["weighted_airl"], color="C1", label="(1 - alpha) L_AIRL")
    ax_l.plot(MEANS, out["total"], color="k", linewidth=2, label="their sum: the actor's loss")
    y0 = float(np.interp(CURRENT_MEAN, MEANS, out["total"]))
    direction = -np.sign(out["gradient"])
    ax_l.annotate("", xy=(CURRENT_MEAN + 0.4 * direction, y0), xytext=(CURRENT_MEAN, y0),
                  arrowprops={"arrowstyle": "->", "color": "C3", "linewidth": 2})
    ax_l.axvline(out["best_mean"], color="gray", linestyle=":", linewidth=1, label=f"minimum: {out['best_mean']:.2f}")
    ax_l.set_xlabel("policy mean (before tanh)")
    ax_l.set_ylabel("actor loss")
    ax_l.set_title("red arrow: the gradient step from the current policy", fontsize=9)
    ax_l.legend(fontsize=7)
    actions = np.linspace(-1, 1, 101)
    a = torch.as_tensor(actions)
    ax_q.plot(actions, _q(a, Q_DAC_BEST, Q_DAC_CURVATURE).numpy(), color="C0", label="Q_DAC (DAC's critic)")
    ax_q.plot(actions, _q(a, Q_AIRL_BEST, Q_AIRL_CURVATURE).numpy(), color="C1", label="Q_AIRL (AIRL's critic)")
    ax_q.axvline(math.tanh(out["best_mean"]), color="k", linestyle="--", linewidth=1,
                 label=f"tanh(best mean) = {math.tanh(out['best_mean']):.2f}")
    ax_q.set_xlabel("action a")
    ax_q.set_ylabel("Q(s, a) of one state")
    ax_q.legend(fontsize=7)
    caption = (f"At alpha {alpha:g} the actor follows {'DAC' if alpha == 1 else 'AIRL' if alpha == 0 else 'both'}"
               f"{'' if alpha in (0, 1) else ' critics'}: the gradient at the current mean {CURRENT_MEAN:g} is "
               f"{out['gradient']:+.3f}, so the step moves the mean {'up' if out['gradient'] < 0 else 'down'}, towards "
               f"{out['best_mean']:.2f}. alpha 1 is DAC's actor loss alone, alpha 0 AIRL's.")
    return _png(fig), caption


def alpha_control(alpha: float = 0.5) -> LessonControl:
    """The alpha lesson: a slider over alpha and the two weighted actor losses."""
    slider = widgets.FloatSlider(value=alpha, min=0.0, max=1.0, step=0.05, description="alpha",
                                 continuous_update=False)
    return LessonControl("DAC-regulated AIRL: alpha L_DAC + (1 - alpha) L_AIRL", {"alpha": slider},
                         lambda v: alpha_png(v["alpha"]))


__all__ = ["LessonControl", "gradient_penalty_control", "absorbing_control", "alpha_control",
           "train_toy_discriminator", "toy_blobs", "chain_values", "chain_episode", "mixed_actor_losses",
           "gradient_penalty_png", "absorbing_png", "alpha_png", "ToyDiscriminator", "ChainValues"]
