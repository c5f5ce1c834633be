"""The lab checkers accept the reference solutions and reject plausible wrong answers with their own hint."""

from __future__ import annotations

import time

import numpy as np
import pytest
import torch
from torch.nn import functional as F

from dacairl.envs import wrap_absorbing
from dacairl.ui.checkers import (CHECKERS, CheckResult, DAC_CASES, _dac_case, check_airl_discriminator,
                                 check_dac_discriminator_loss, check_wrap_absorbing)
from dacairl.ui.labs import SOLUTIONS, solution_function


def variant(name: str, *replacements: tuple[str, str]):
    """The solution of ``name`` with each ``(old, new)`` replaced once (each ``old`` must occur)."""
    source = SOLUTIONS[name]
    for old, new in replacements:
        assert source.count(old) == 1, f"{old!r} is not once in the solution of {name}"
        source = source.replace(old, new)
    namespace: dict = {"np": np, "torch": torch, "F": F}  # what a lab notebook's first cell imports
    exec(compile(source, f"<variant of {name}>", "exec"), namespace)
    return namespace[name]


#: (exercise, id, replacements, words the hint must contain).
WRONG_ANSWERS = [
    # 1. DAC's discriminator loss
    ("dac_discriminator_loss", "half-weighted BCE", [("bce = (F.", "bce = 0.5 * (F.")], "weighted 0.5"),
    ("dac_discriminator_loss", "penalty on expert rows",
     [("x_mix = (w * expert_x + (1 - w) * policy_x)", "x_mix = (expert_x)")], "expert rows only"),
    ("dac_discriminator_loss", "penalty on policy rows",
     [("x_mix = (w * expert_x + (1 - w) * policy_x)", "x_mix = (policy_x)")], "policy rows only"),
    ("dac_discriminator_loss", "squared norm",
     [("((grad.norm(dim=1) - 1) ** 2)", "(grad.norm(dim=1) ** 2)")], "mean(||grad||^2)"),
    ("dac_discriminator_loss", "swapped labels",
     [("(logit_e, torch.ones_like(logit_e))", "(logit_e, torch.zeros_like(logit_e))"),
      ("(logit_p, torch.zeros_like(logit_p))", "(logit_p, torch.ones_like(logit_p))")], "labels are swapped"),
    ("dac_discriminator_loss", "missing lambda", [("bce + grad_penalty * penalty", "bce + penalty")],
     "missing its weight"),
    ("dac_discriminator_loss", "eps on the policy rows",
     [("w * expert_x + (1 - w) * policy_x", "w * policy_x + (1 - w) * expert_x")],
     "this exercise's convention"),
    ("dac_discriminator_loss", "one-sided penalty",
     [("((grad.norm(dim=1) - 1) ** 2)", "((grad.norm(dim=1) - 1).clamp(min=0) ** 2)")], "one-sided"),
    ("dac_discriminator_loss", "no create_graph", [("create_graph=True", "create_graph=False")],
     "create_graph=True"),
    ("dac_discriminator_loss", "norm of the whole batch", [("grad.norm(dim=1)", "grad.norm()")],
     "one norm over the whole batch"),
    ("dac_discriminator_loss", "lambda hard-coded",
     [("bce + grad_penalty * penalty", "bce + 10.0 * penalty")], "not a fixed 10"),
    # 2. Absorbing states
    ("wrap_absorbing", "wraps truncations",
     [("new_next[terminated] = s_a", "new_next[terminated | truncated] = s_a"),
      ("k = int(terminated.sum())", "k = int((terminated | truncated).sum())")], "wrapped truncations"),
    ("wrap_absorbing", "absorbs truncations without a self-loop",
     [("new_next[terminated] = s_a", "new_next[terminated | truncated] = s_a")], "wrapped truncations"),
    ("wrap_absorbing", "no self-loop", [("k = int(terminated.sum())", "k = 0")], "no self-loop rows"),
    ("wrap_absorbing", "non-zero action",
     [("np.zeros((k, actions.shape[1]), dtype=actions.dtype)", "actions[terminated]")], "zero action"),
    ("wrap_absorbing", "indicator 1 on ordinary states",
     [("zeros = np.zeros((len(obs), 1)", "zeros = np.ones((len(obs), 1)")],
     "indicator must be 0"),
    ("wrap_absorbing", "terminal observation kept",
     [("new_next[terminated] = s_a", "new_next[terminated, -1] = 1.0")], "zeros with the indicator 1"),
    ("wrap_absorbing", "no indicator",
     [("zeros = np.zeros((len(obs), 1)", "zeros = np.zeros((len(obs), 0)"),
      ("s_a = np.zeros(d + 1,", "s_a = np.zeros(d,")], "no indicator feature"),
    ("wrap_absorbing", "self-loop that does not loop",
     [("np.concatenate([new_next, loops]))", "np.concatenate([new_next, 0 * loops]))")], "loop"),
    # 3. AIRL
    ("airl_discriminator", "missing (1 - terminated)",
     [("gamma * (1 - terminated) * h(next_obs)", "gamma * h(next_obs)")], "(1 - terminated)"),
    ("airl_discriminator", "+ log pi", [("logit = f - log_prob", "logit = f + log_prob")], "adds log pi"),
    ("airl_discriminator", "h(s') without gamma",
     [("gamma * (1 - terminated) * h(next_obs)", "(1 - terminated) * h(next_obs)")], "missing gamma"),
    ("airl_discriminator", "+ h(s)", [("h(next_obs) - h(obs)", "h(next_obs) + h(obs)")], "adds h(s)"),
    ("airl_discriminator", "gamma hard-coded",
     [("f = g(obs) + gamma *", "f = g(obs) + 0.99 *")], "gamma argument"),
    ("airl_discriminator", "reward f", [("reward = logit ", "reward = f ")], "Your reward is f"),
    ("airl_discriminator", "unstable reward",
     [("reward = logit ", "reward = torch.log(torch.sigmoid(logit)) - torch.log(1 - torch.sigmoid(logit)) ")],
     "confident discriminator"),
    ("airl_discriminator", "D instead of the logit",
     [("logit = f - log_prob", "logit = torch.sigmoid(f - log_prob)"),
      ("reward = logit ", "reward = f - log_prob ")], "not D"),
    # 4. The mixed actor loss
    ("mixed_actor_loss", "alpha on the wrong term",
     [("alpha * loss_dac + (1 - alpha) * loss_airl", "alpha * loss_airl + (1 - alpha) * loss_dac")],
     "alpha weighs the wrong term"),
    ("mixed_actor_loss", "mean of the twins",
     [("q_dac.min(dim=0).values", "q_dac.mean(dim=0)"), ("q_airl.min(dim=0).values", "q_airl.mean(dim=0)")],
     "minimum"),
    ("mixed_actor_loss", "first critic only",
     [("q_dac.min(dim=0).values", "q_dac[0]"), ("q_airl.min(dim=0).values", "q_airl[0]")], "first critic"),
    ("mixed_actor_loss", "no temperatures",
     [("(temp_dac * log_prob", "(log_prob"), ("(temp_airl * log_prob", "(log_prob")],
     "own entropy temperature"),
    ("mixed_actor_loss", "temperatures swapped",
     [("(temp_dac * log_prob", "(temp_airl_ * log_prob"), ("(temp_airl * log_prob", "(temp_dac * log_prob"),
      ("(temp_airl_ * log_prob", "(temp_airl * log_prob")], "swapped"),
    ("mixed_actor_loss", "detached",
     [("return alpha * loss_dac + (1 - alpha) * loss_airl",
       "return (alpha * loss_dac + (1 - alpha) * loss_airl).detach()")], "no gradient"),
    ("mixed_actor_loss", "maximises",
     [("return alpha * loss_dac", "return -alpha * loss_dac"),
      ("+ (1 - alpha) * loss_airl", "- (1 - alpha) * loss_airl")], "signs are flipped"),
    # 5. The augmented set
    ("augmented_set", "drops expert rows",
     [("[expert[key], pool[key][rows]]", "[expert[key][1:], pool[key][rows]]")],
     "lacks 1 of the 12 expert"),
    ("augmented_set", "replaces the expert set",
     [("rows, need = [], m - len(expert[\"obs\"])", "rows, need = [], m"),
      ("np.concatenate([expert[key], pool[key][rows]])", "pool[key][rows]"),
      ("np.concatenate([expert[\"episode_ids\"], pool[\"episode_ids\"][rows] + offset])",
       "pool[\"episode_ids\"][rows]")], "keep the expert set whole"),
    ("augmented_set", "overshoots m",
     [("take = min(lengths[e], need - len(rows))", "take = lengths[e]"),
      ("if len(rows) == need:", "if len(rows) >= need:")], "more than m"),
    ("augmented_set", "ranks by env reward",
     [("score(pool[\"obs\"], pool[\"actions\"])", "pool[\"rewards\"]")], "environment's reward"),
    ("augmented_set", "ranks by env return",
     [("np.add.reduceat(score(pool[\"obs\"], pool[\"actions\"]), starts) / lengths",
       "np.add.reduceat(pool[\"rewards\"], starts)")], "environment's return"),
    ("augmented_set", "worst first", [("np.argsort(-mean_score", "np.argsort(mean_score")], "lowest-scored"),
    ("augmented_set", "total score", [("starts) / lengths", "starts)")], "total score"),
    ("augmented_set", "actions and rewards misaligned",
     [("pool[key][rows]])", "(pool[key][rows] if key == 'obs' else pool[key][:len(rows)])])")],
     "'actions' are not the rows you chose"),
    ("augmented_set", "rewards misaligned",
     [("pool[key][rows]])", "(pool[key][:len(rows)] if key == 'rewards' else pool[key][rows])])")],
     "'rewards' are not the rows you chose"),
    ("augmented_set", "obs only", [("return out", "return {'obs': out['obs']}")],
     "lacks 'actions', 'rewards', 'episode_ids'"),
    ("augmented_set", "episode ids not shifted",
     [("offset = expert[\"episode_ids\"].max() + 1", "offset = 0")],
     "episode ids clash"),
    ("augmented_set", "skips an episode that does not fit",
     [("""    for e in order:
        take = min(lengths[e], need - len(rows))
        rows.extend(range(starts[e], starts[e] + take))
        if len(rows) == need:
            break
""", """    for e in order:
        if lengths[e] <= need - len(rows):
            rows.extend(range(starts[e], starts[e] + lengths[e]))
    for e in order:
        if len(rows) < need and starts[e] not in rows:
            rows.extend(range(starts[e], starts[e] + need - len(rows)))
""")], "did not fit whole"),
    ("augmented_set", "cut keeps the episode's end",
     [("rows.extend(range(starts[e], starts[e] + take))",
       "rows.extend(range(starts[e] + lengths[e] - take, starts[e] + lengths[e]))")], "FIRST transitions"),
    ("augmented_set", "rank order", [("rows = np.sort(rows)", "rows = np.asarray(rows)")], "not in id order"),
    ("augmented_set", "score of zero actions",
     [("score(pool[\"obs\"], pool[\"actions\"])", "score(pool[\"obs\"], np.zeros_like(pool[\"actions\"]))")],
     "zero actions"),
    ("augmented_set", "ignores the score", [("if score is not None:", "if False:")], "rank them by it"),
    # 6. SAC's target and actor loss
    ("sac_losses", "max of the twins", [("q_next.min(dim=0).values", "q_next.max(dim=0).values")],
     "larger twin"),
    ("sac_losses", "mean of the twins", [("q_next.min(dim=0).values", "q_next.mean(dim=0)")],
     "averages the twins"),
    ("sac_losses", "missing (1 - terminated)",
     [("gamma * (1 - terminated) * soft_value", "gamma * soft_value")], "(1 - terminated)"),
    ("sac_losses", "truncated as done", [("(1 - terminated)", "(1 - truncated)")],
     "truncated as the done flag"),
    ("sac_losses", "stops at truncations too",
     [("(1 - terminated)", "(1 - torch.maximum(terminated, truncated))")], "truncations as well"),
    ("sac_losses", "+ log pi in the target",
     [("- temperature * next_log_prob", "+ temperature * next_log_prob")], "wrong sign"),
    ("sac_losses", "log pi of the current action in the target",
     [("temperature * next_log_prob", "temperature * log_prob")], "log pi(a'|s') of the next action"),
    ("sac_losses", "target not detached", [("with torch.no_grad():", "if True:")], "carries a gradient"),
    ("sac_losses", "missing gamma", [("rewards + gamma * (1", "rewards + (1")], "missing gamma"),
    ("sac_losses", "no temperature in the target",
     [("- temperature * next_log_prob", "- next_log_prob")], "missing the temperature"),
    ("sac_losses", "actor: max of the twins",
     [("q_new.min(dim=0).values", "q_new.max(dim=0).values")], "actor loss takes the larger twin"),
    ("sac_losses", "actor: mean of the twins", [("q_new.min(dim=0).values", "q_new.mean(dim=0)")],
     "actor loss averages"),
    ("sac_losses", "actor: signs flipped",
     [("(temperature * log_prob - q_new.min(dim=0).values)",
       "(q_new.min(dim=0).values - temperature * log_prob)")],
     "signs flipped"),
    ("sac_losses", "actor: next log pi",
     [("(temperature * log_prob -", "(temperature * next_log_prob -")], "of the next state"),
    ("sac_losses", "actor: no temperature", [("(temperature * log_prob -", "(log_prob -")],
     "actor loss is missing the temperature"),
    ("sac_losses", "actor: detached", [(".mean()\n    return", ".mean().detach()\n    return")],
     "no gradient"),
    # 7. The termination term of a transferred reward
    ("transfer_reward", "missing gamma",
     [("terminated * gamma * g_absorbing", "terminated * g_absorbing")], "missing gamma in its numerator"),
    ("transfer_reward", "one step of the self-loop",
     [("gamma * g_absorbing / (1 - gamma)", "gamma * g_absorbing")], "one step of the self-loop"),
    ("transfer_reward", "applied on truncation too",
     [("terminated * gamma", "np.maximum(terminated, truncated) * gamma")], "at truncations too"),
    ("transfer_reward", "truncation instead of termination",
     [("terminated * gamma", "truncated * gamma")], "instead of terminations"),
    ("transfer_reward", "sign", [("return g + terminated", "return g - terminated")], "wrong sign"),
    ("transfer_reward", "replaces g(s_t)",
     [("return g + terminated * gamma * g_absorbing / (1 - gamma)",
       "return np.where(terminated > 0, gamma * g_absorbing / (1 - gamma), g)")], "do not replace it"),
    ("transfer_reward", "g(s_t) instead of g(s_a)", [("gamma * g_absorbing", "gamma * g")],
     "g(s_t) of the terminating"),
    ("transfer_reward", "gamma hard-coded",
     [("terminated * gamma * g_absorbing / (1 - gamma)", "terminated * 0.99 * g_absorbing / (1 - 0.99)")],
     "not a fixed 0.99"),
    # 8. BipedalWalker's reward
    ("walker_reward", "the shaping, not its change",
     [("reward = 0.0 if prev_shaping is None else shaping - prev_shaping", "reward = shaping")],
     "change of the shaping"),
    ("walker_reward", "no torque cost",
     [("    reward -= 0.00035 * MOTORS_TORQUE * np.clip(np.abs(action), 0, 1).sum()\n", "")],
     "torque cost is missing"),
    ("walker_reward", "unclipped torque cost", [("np.clip(np.abs(action), 0, 1)", "np.abs(action)")],
     "Clip |a_i|"),
    ("walker_reward", "no motors' torque", [("0.00035 * MOTORS_TORQUE *", "0.00035 *")], "factor 80"),
    ("walker_reward", "torque cost earned", [("reward -= 0.00035", "reward += 0.00035")], "paid, not earned"),
    ("walker_reward", "-100 added", [("reward = -100.0", "reward -= 100.0")], "replaces the step's reward"),
    ("walker_reward", "signed angle", [("5.0 * abs(obs[0])", "5.0 * obs[0]")], "either way"),
    ("walker_reward", "no SCALE", [("130 * x / SCALE", "130 * x")], "130 x / SCALE"),
    ("walker_reward", "no angle term", [("130 * x / SCALE - 5.0 * abs(obs[0])", "130 * x / SCALE")],
     "both terms"),
    ("walker_reward", "x < 0 forgotten", [("if hull_touched or x < 0:", "if hull_touched:")], "x < 0"),
    ("walker_reward", "the angle of the wrong feature", [("abs(obs[0])", "abs(obs[1])")], "obs[0]"),
    # 9. A bootstrap interval
    ("bootstrap_interval", "without replacement",
     [("index = rng.integers(0, len(x), size=(n_resamples, len(x)))",
       "index = np.stack([rng.permutation(len(x)) for _ in range(n_resamples)])")], "with replacement"),
    ("bootstrap_interval", "normal approximation",
     [("    low, high = np.quantile(means, [tail, 1 - tail])\n",
       "    half = 1.96 * x.std(ddof=1) / len(x) ** 0.5\n"
       "    low, high = x.mean() - half, x.mean() + half\n")],
     "normal approximation"),
    ("bootstrap_interval", "percentiles of the values",
     [("np.quantile(means, [tail, 1 - tail])", "np.quantile(x, [tail, 1 - tail])")], "values themselves"),
    ("bootstrap_interval", "one tail of 5%", [("tail = (1 - confidence) / 2", "tail = 1 - confidence")],
     "each tail holds"),
    ("bootstrap_interval", "medians",
     [("means = x[index].mean(axis=1)", "means = np.median(x[index], axis=1)")],
     "medians"),
    ("bootstrap_interval", "global random state",
     [("index = rng.integers(0, len(x), size=(n_resamples, len(x)))",
       "index = np.random.randint(0, len(x), size=(n_resamples, len(x)))")], "global state"),
    ("bootstrap_interval", "one resample per seed", [("size=(n_resamples, len(x))", "size=(len(x), len(x))")],
     "interval is about"),
    # 10. What h adds to a return
    ("shaping_gap", "sign", [("return end - h_start", "return h_start - end")], "sign is flipped"),
    ("shaping_gap", "one discount short", [("gamma ** steps * h_end", "gamma ** (steps - 1) * h_end")],
     "gamma^(T-1) * gamma"),
    ("shaping_gap", "end undiscounted", [("gamma ** steps * h_end", "h_end")], "not h(s_T)"),
    ("shaping_gap", "termination ignored", [("0.0 if terminated else gamma", "gamma")], "-h(s_0) alone"),
    ("shaping_gap", "the end always dropped", [("0.0 if terminated else gamma ** steps * h_end", "0.0")],
     "time limit keeps"),
    ("shaping_gap", "start discounted", [("return end - h_start", "return end - gamma * h_start")],
     "gamma^0 = 1"),
    ("shaping_gap", "gamma^t summed as T", [("gamma ** steps * h_end", "gamma * steps * h_end")],
     "the return of f minus that of g is"),
    ("sac_losses", "a truncation cancels a termination",
     [("target = rewards + gamma * (1 - terminated) * soft_value",
       "target = rewards + gamma * (1 - terminated * (1 - truncated)) * soft_value")], "On a batch of 12"),
    ("transfer_reward", "a truncation cancels a termination",
     [("return g + terminated * gamma", "return g + terminated * (1 - truncated) * gamma")], "differs"),
    ("walker_reward", "None read as a shaping of 0",
     [("reward = 0.0 if prev_shaping is None else shaping - prev_shaping",
       "reward = shaping - (prev_shaping or 0.0)")], "None is not a shaping of 0"),
    ("walker_reward", "-100 before the torque cost",
     [("    reward -= 0.00035 * MOTORS_TORQUE * np.clip(np.abs(action), 0, 1).sum()\n", ""),
      ("        reward = -100.0\n",
       "        reward = -100.0\n    reward -= 0.00035 * MOTORS_TORQUE"
       " * np.clip(np.abs(action), 0, 1).sum()\n")],
     "set it last"),
    ("bootstrap_interval", "95% whatever the confidence", [("tail = (1 - confidence) / 2", "tail = 0.025")],
     "use the confidence argument"),
    ("bootstrap_interval", "confidence / 2 tails", [("tail = (1 - confidence) / 2", "tail = confidence / 2")],
     "not confidence / 2"),
    ("bootstrap_interval", "a generator of its own",
     [("index = rng.integers(", "index = np.random.default_rng(0).integers(")], "generator of your own"),
    ("augmented_set", "ranks single transitions",
     [("""        mean_score = np.add.reduceat(score(pool["obs"], pool["actions"]), starts) / lengths
        order = np.argsort(-mean_score, kind="stable")
""", """        need = m - len(expert["obs"])
        best = np.argsort(-score(pool["obs"], pool["actions"]), kind="stable")[:need]
        starts, lengths, order = best, np.ones_like(best), np.arange(len(best))
""")], "single transitions"),
]


@pytest.mark.parametrize("name", list(CHECKERS))
def test_solution_passes_fast(name, capsys):
    fn = solution_function(name)
    CHECKERS[name](fn)  # the first call pays torch's one-time set-up
    capsys.readouterr()
    start = time.perf_counter()
    result = CHECKERS[name](fn)
    elapsed = time.perf_counter() - start
    assert isinstance(result, CheckResult) and result and result.passed
    out = capsys.readouterr().out
    assert out.startswith("PASS  Correct!") and out.count("\n") == 1
    assert elapsed < 0.5


@pytest.mark.parametrize("name, label, replacements, hint", WRONG_ANSWERS,
                         ids=[f"{w[0]}-{w[1]}" for w in WRONG_ANSWERS])
def test_wrong_answer_is_rejected_with_its_hint(name, label, replacements, hint, capsys):
    result = CHECKERS[name](variant(name, *replacements))
    assert not result and result.passed is False
    assert hint in result.message, result.message
    out = capsys.readouterr().out
    assert out.startswith("FAIL  ") and hint in out and "Traceback" not in out


def test_every_checker_has_at_least_two_wrong_answers():
    counts = {name: sum(w[0] == name for w in WRONG_ANSWERS) for name in CHECKERS}
    assert min(counts.values()) >= 2, counts


@pytest.mark.parametrize("name", list(CHECKERS))
def test_a_raising_function_gets_one_sentence(name, capsys):
    def broken(*args, **kwargs):
        raise ValueError("obs has the wrong shape\nsecond line")

    result = CHECKERS[name](broken)
    assert not result
    assert result.message == "Your function raised ValueError: obs has the wrong shape."  # its first line
    assert "Traceback" not in capsys.readouterr().out


@pytest.mark.parametrize("name", list(CHECKERS))
def test_the_untouched_exercise_says_complete_the_todo(name):
    def todo(*args, **kwargs):
        raise NotImplementedError("complete this part")

    result = CHECKERS[name](todo)
    assert not result
    assert result.message == "Your function still raises NotImplementedError: complete its TODO first."


def test_a_return_value_the_checker_cannot_use_gets_one_sentence():
    result = check_wrap_absorbing(lambda *args: (np.zeros((3, 4)), {"not": "an array"}, np.zeros((3, 4))))
    assert not result and "Return three arrays" in result.message
    result = CHECKERS["mixed_actor_loss"](lambda logp, *rest: "0.5")
    assert not result and result.message == "Your loss should be a tensor of shape (), got str."
    solve = solution_function("augmented_set")
    result = CHECKERS["augmented_set"](lambda expert, pool, m, score: {**solve(expert, pool, m, score),
                                                                      "actions": 5})
    assert not result and result.message.startswith("The checker could not use what your function returned "
                                                    "(TypeError: object of type 'int' has no len()")


def test_not_a_function():
    result = check_wrap_absorbing(None)
    assert not result and "Pass your function itself" in result.message


def test_checkers_leave_the_caller_random_state_alone():
    torch.manual_seed(123)
    expected = torch.rand(3)
    torch.manual_seed(123)
    for name in CHECKERS:
        CHECKERS[name](solution_function(name))
    assert torch.equal(torch.rand(3), expected)


def test_checkers_are_deterministic():
    wrong = variant("dac_discriminator_loss",
                    ("bce + grad_penalty * penalty", "bce + 0.9 * grad_penalty * penalty"))
    first, second = check_dac_discriminator_loss(wrong), check_dac_discriminator_loss(wrong)
    assert first.message == second.message and "the reference" in first.message


def test_dac_reference_is_the_hand_formula():
    """The checker's reference on each case equals BCE sum + lambda * mean((||grad|| - 1)^2), by hand.

    The hand version differentiates the tanh MLP explicitly (a linear layer w.x + b under tanh has the
    input gradient W^T diag(1 - tanh^2) ...), so it checks the library's penalty, not autograd against itself.
    """
    from dacairl.ui.checkers import _dac_reference

    for seed, batch, obs_dim, act_dim, lam, activation, steepness, _ in DAC_CASES:
        if activation != "tanh":
            continue
        disc, expert, policy = _dac_case(seed, batch, obs_dim, act_dim, lam, activation, steepness)
        eps = torch.rand(batch, generator=torch.Generator().manual_seed(2000 + seed))
        l1, _, l2, _, l3 = disc.net
        with torch.no_grad():
            def logit(x):
                return l3(torch.tanh(l2(torch.tanh(l1(x))))).squeeze(-1)

            def grad(x):
                h1 = torch.tanh(l1(x))
                h2 = torch.tanh(l2(h1))
                d2 = (1 - h2 ** 2) * l3.weight  # (B, H2)
                d1 = (d2 @ l2.weight) * (1 - h1 ** 2)
                return d1 @ l1.weight

            bce = (-F.logsigmoid(logit(expert)).mean()) + (-F.logsigmoid(-logit(policy)).mean())
            x_mix = eps[:, None] * expert + (1 - eps[:, None]) * policy
            penalty = ((grad(x_mix).norm(dim=1) - 1) ** 2).mean()
            hand = bce + lam * penalty
        assert torch.allclose(_dac_reference(disc, expert, policy, 2000 + seed), hand, rtol=1e-5, atol=1e-6)


def test_absorbing_reference_agrees_with_the_library_on_the_checker_cases():
    """The solution and dacairl.envs.wrap_absorbing agree row for row (they are what the checker compares)."""
    from dacairl.ui.checkers import ABSORBING_CASES, _episodes

    solve = solution_function("wrap_absorbing")
    for seed, spec, _ in ABSORBING_CASES:
        obs, actions, next_obs, terminated, truncated = _episodes(seed, spec)
        mine = solve(obs, actions, next_obs, terminated, truncated)
        ref = wrap_absorbing(obs, actions, next_obs, terminated)
        for a, b in zip(mine, (ref.obs, ref.actions, ref.next_obs)):
            np.testing.assert_array_equal(a, b)


def test_airl_large_logit_case_needs_a_stable_reward():
    """A naive log(sigmoid) reward is right on ordinary batches and only the confident case rejects it."""
    naive_reward = "reward = torch.log(torch.sigmoid(logit)) - torch.log(1 - torch.sigmoid(logit)) "
    naive = variant("airl_discriminator", ("reward = logit ", naive_reward))
    stable = variant("airl_discriminator",
                     ("reward = logit ", "reward = F.logsigmoid(logit) - F.logsigmoid(-logit) "))
    assert not check_airl_discriminator(naive)
    assert check_airl_discriminator(stable)


def test_result_repr_and_notebook_display():
    result = CheckResult("x", True, "Correct!")
    assert repr(result) == "CheckResult('x', passed=True)"
    assert result._ipython_display_() is None


def test_augmented_reference_is_the_library_and_its_score_reads_the_actions():
    """The solution returns the library's augmented set (take_episodes + concatenate) on every case, ids
    included, and the checker's score changes with the actions (so score(obs, zeros) is caught)."""
    from dacairl.ui.checkers import AUGMENT_CASES, _augment_data, _augment_reference, _augment_score, _plain

    expert, pool = _augment_data()
    solve = solution_function("augmented_set")
    for extra, with_score, _ in AUGMENT_CASES:
        score = _augment_score if with_score else None
        mine = solve(_plain(expert), _plain(pool), len(expert) + extra, score)
        ref = _augment_reference(expert, pool, extra, score)
        assert set(ref) == set(mine)
        for key in ref:
            np.testing.assert_array_equal(mine[key], ref[key])
        ids = ref["episode_ids"]
        assert not set(ids[:len(expert)]) & set(ids[len(expert):]), "no expert and DAC episode share an id"
    assert not np.allclose(_augment_score(pool.obs, pool.actions), _augment_score(pool.obs, 0 * pool.actions))


def test_sac_reference_target_is_the_library():
    """The checker's target y, put into the critics' loss, gives SAC.compute_loss_q's loss (same a' ~ pi)."""
    from dacairl.ui.checkers import SAC_CASES, _sac_case

    for seed, batch, gamma, temperature, term_rows, trunc_rows, _ in SAC_CASES:
        agent, data, inputs, reference_y, _ = _sac_case(seed, batch, gamma, temperature, term_rows,
                                                        trunc_rows)
        assert float(agent.temperature) == pytest.approx(temperature)
        torch.manual_seed(8000 + seed)  # the a' the checker drew
        loss, _ = agent.compute_loss_q(data, data.rewards)
        with torch.no_grad():
            mine = (agent.critic(data.obs, data.actions) - reference_y).pow(2).mean(dim=1).sum()
        assert torch.allclose(loss, mine, rtol=1e-6, atol=1e-7)
        # a row only truncated bootstraps (the library's batch has no truncation flag at all); one both
        # truncated and terminated does not
        truncated, terminated = inputs[2].bool(), inputs[1].bool()
        assert (data.terminated[truncated & ~terminated] == 0).all()
        assert (data.terminated[truncated & terminated] == 1).all()


def test_transfer_reference_is_the_shipped_reward_files_rule():
    """The in-memory rewards of the checker have the g(s_a) each case asks for, and a shipped reward file adds
    the same gamma g(s_a) / (1 - gamma) as the solution at a termination."""
    from pathlib import Path

    from dacairl.algorithms.airl_reward import load_reward
    from dacairl.ui.checkers import TRANSFER_CASES, _transfer_reward_of

    for seed, _, _, absorbing_value, _, _, _ in TRANSFER_CASES:
        reward = _transfer_reward_of(seed, absorbing_value)
        assert reward.absorbing_reward == pytest.approx(absorbing_value, abs=1e-6)
    files = sorted((Path(__file__).resolve().parent.parent / "assets/results/policies").glob("*.reward_g.pt"))
    reward = load_reward(files[0])
    obs = np.random.default_rng(0).normal(size=(4, reward.obs_dim)).astype(np.float32)
    flags = np.array([0, 1, 0, 1], np.float32)
    solve = solution_function("transfer_reward")
    mine = solve(reward(obs), reward.absorbing_reward, flags, np.zeros(4, np.float32), 0.99)
    np.testing.assert_allclose(mine, reward(obs, terminated=flags, gamma=0.99), rtol=1e-5, atol=1e-4)
