"""Tests of dacairl.algorithms.mixed (DAC-regulated AIRL): alpha = 1 / 0 are exactly the DAC-SAC / AIRL-SAC actor
losses, the gradient is the mix of the two, AIRL on absorbing-state transitions, rewards from
the current discriminators, both discriminators on the same data, the run folder, resume, determinism,
and ``python -m dacairl train mixed``."""

from __future__ import annotations

import json
import math
from dataclasses import replace

from crash_helpers import Crash, crash_at
import numpy as np
import pytest
import torch

import dacairl
from cli_helpers import cli
from dacairl.algorithms.airl_reward import load_reward
from dacairl.data import to_absorbing
from dacairl.algorithms.discriminators import AIRLDiscriminatorConfig, DACDiscriminatorConfig
from dacairl.io import read_metrics, safe_torch_load
from dacairl.learners import RunConfig, SAC, SACConfig
from dacairl.learners.replay import Batch
from dacairl.algorithms.mixed import Mixed, MixedConfig

ENV = "InvertedPendulum-v5"
STEPS, STARTS = 300, 150
RUN = RunConfig(env_id=ENV, total_steps=STEPS, eval_every=0, eval_episodes=1, log_every=50,
                checkpoint_every=150)


def tiny(alpha=0.5, **kw) -> MixedConfig:
    kw = {"disc_batch_size": 32, **kw}
    return MixedConfig(alpha=alpha, sac=SACConfig(hidden=(32, 32), learning_starts=STARTS, batch_size=32,
                                                  buffer_size=5_000),
                       dac_disc=DACDiscriminatorConfig(hidden=(32,)),
                       airl_disc=AIRLDiscriminatorConfig(reward_hidden=(16,), potential_hidden=(16,)), **kw)


def ready(expert, falling, alpha=0.5, temperature=0.3, **kw) -> tuple[Mixed, Batch]:
    """A set-up trainer whose replay holds the falling policy's wrapped transitions (100 terminations,
    100 absorbing loops, a cut episode), its temperature off 1, and that whole replay as one batch."""
    mixed = Mixed(expert, tiny(alpha, **kw))
    mixed.setup(RUN)
    w = to_absorbing(falling)
    mixed.buffer.add_batch(w.obs, w.actions, np.full(len(w.obs), 123.0), w.next_obs, np.zeros(len(w.obs)))
    with torch.no_grad():
        mixed.learner.log_temperature.fill_(math.log(temperature))
    return mixed, mixed.buffer.all()


def by_hand_actor_losses(learner, batch, seed, every_row=False) -> tuple[torch.Tensor, torch.Tensor]:
    """(L_DAC, L_AIRL) by hand from the actor and both critics, on the a~ drawn after ``manual_seed(seed)``:
    means over the rows not in s_a, or over ``every_row``."""
    torch.manual_seed(seed)
    action, logp = learner.actor(batch.obs)
    temp = learner.log_temperature.detach().exp()  # DAC's half: SAC's tuned temperature; AIRL's: fixed at 1
    q_dac, q_airl = learner.critic(batch.obs, action), learner.critic_airl(batch.obs, action)
    per_row_dac = temp * logp - torch.minimum(q_dac[0], q_dac[1])
    per_row_airl = 1.0 * logp - torch.minimum(q_airl[0], q_airl[1])
    real = slice(None) if every_row else batch.obs[:, -1] == 0
    return per_row_dac[real].mean(), per_row_airl[real].mean()


def hand_f(disc, obs, next_obs, terminated):
    with torch.no_grad():
        g, h, h_next = disc.g(obs).squeeze(-1), disc.h(obs).squeeze(-1), disc.h(next_obs).squeeze(-1)
    return g + disc.gamma * (1.0 - terminated) * h_next - h


# ---- alpha -----------------------------------------------------------------------------------------

@pytest.mark.parametrize("alpha", [-0.01, 1.5, math.nan, math.inf])
def test_alpha_outside_the_unit_interval_is_refused(alpha):
    with pytest.raises(ValueError, match=r"alpha .*must be in \[0, 1\], got"):
        MixedConfig(alpha=alpha)
    with pytest.raises(ValueError, match=r"must be in \[0, 1\]"):
        replace(MixedConfig(), alpha=alpha)  # as experiments' overrides set it


def test_config_defaults_and_errors(expert):
    cfg = MixedConfig()
    assert cfg.airl_temperature == 1.0 and cfg.sac.autotune  # AIRL's half fixed at 1, DAC's tuned
    with pytest.raises(ValueError, match="airl_temperature"):
        MixedConfig(airl_temperature=0.0)
    assert cfg.alpha == 0.5 and cfg.learner == "sac" and cfg.dac_disc.grad_penalty == 10.0
    assert MixedConfig(alpha=1).alpha == 1.0 and isinstance(MixedConfig(alpha=0).alpha, float)
    with pytest.raises(ValueError, match="learner must be one of"):
        Mixed(expert, replace(cfg, learner="td3"))
    with pytest.raises(ValueError, match=r"InvertedPendulum-v5.*Hopper-v5"):
        Mixed(expert, tiny()).train(replace(RUN, env_id="Hopper-v5"), progress=False)


# ---- the actor loss --------------------------------------------------------------------------------

@pytest.mark.parametrize("absorbing_in_actor_loss", [False, True])
@pytest.mark.parametrize("alpha", [1.0, 0.0])
def test_alpha_one_and_zero_are_the_pure_actor_losses(expert, falling, alpha, absorbing_in_actor_loss):
    mixed, batch = ready(expert, falling, alpha, absorbing_in_actor_loss=absorbing_in_actor_loss)
    learner = mixed.learner
    assert (batch.obs[:, -1] == 1).sum() == 100  # the falling policy's self-loops are in the batch
    assert learner.actor_skips_absorbing is not absorbing_in_actor_loss
    ref_dac, ref_airl = (x.detach() for x in by_hand_actor_losses(learner, batch, 7, absorbing_in_actor_loss))
    assert not torch.allclose(ref_dac, ref_airl)  # two different critics: the test can tell them apart
    torch.manual_seed(7)
    loss, info = learner.compute_loss_pi(batch)
    torch.testing.assert_close(loss.detach(), ref_dac if alpha == 1.0 else ref_airl)
    torch.testing.assert_close(info["losses/actor_loss_dac"], ref_dac)
    torch.testing.assert_close(info["losses/actor_loss_airl"], ref_airl)
    # ... and the pure algorithms' own learner, SAC with the same actor and that half's critic and
    # temperature, under the same rule for s_a (DAC: Q_DAC, the tuned temperature; AIRL: Q_AIRL, 1)
    sac = SAC(learner.obs_dim, learner.act_dim, learner.low, learner.high, learner.config,
              **mixed.absorbing_rules())
    sac.actor.load_state_dict(learner.actor.state_dict())
    sac.critic.load_state_dict((learner.critic if alpha == 1.0 else learner.critic_airl).state_dict())
    with torch.no_grad():
        sac.log_temperature.copy_(learner.log_temperature if alpha == 1.0 else torch.tensor(0.0))
    torch.manual_seed(7)
    torch.testing.assert_close(sac.compute_loss_pi(batch)[0].detach(), loss.detach())


def test_actor_gradient_is_the_mix_of_the_two_gradients(expert, falling):
    alpha = 0.3
    mixed, batch = ready(expert, falling, alpha)
    learner = mixed.learner
    params = list(learner.actor.parameters())
    torch.manual_seed(3)
    grad_mixed = torch.autograd.grad(learner.compute_loss_pi(batch)[0], params)
    loss_dac, loss_airl = by_hand_actor_losses(learner, batch, seed=3)
    grad_dac = torch.autograd.grad(loss_dac, params, retain_graph=True)
    grad_airl = torch.autograd.grad(loss_airl, params)
    for g, gd, ga in zip(grad_mixed, grad_dac, grad_airl):
        torch.testing.assert_close(g, alpha * gd + (1 - alpha) * ga)
    assert any(not torch.allclose(gd, ga) for gd, ga in zip(grad_dac, grad_airl))


@pytest.mark.parametrize("absorbing_action", ["policy", "zero"])
def test_both_critics_bootstrap_through_the_absorbing_state(expert, falling, absorbing_action):
    mixed, batch = ready(expert, falling, absorbing_action=absorbing_action)
    learner = mixed.learner
    rewards = learner.reward_fn(batch)
    torch.manual_seed(11)
    _, info = learner.compute_loss_q(batch, rewards)
    torch.manual_seed(11)
    with torch.no_grad():
        next_action, next_logp = learner.actor(batch.next_obs)
        if absorbing_action == "zero":  # s_a: its self-loop's zero action, log pi 0, for both critics
            into = batch.next_obs[:, -1] == 1
            next_action, next_logp = next_action.masked_fill(into[:, None], 0.0), next_logp.masked_fill(into, 0.0)
        temp, gamma = learner.log_temperature.exp(), learner.config.gamma
        v_dac = learner.critic_target(batch.next_obs, next_action).min(0).values - temp * next_logp
        v_airl = learner.critic_airl_target(batch.next_obs, next_action).min(0).values - 1.0 * next_logp
        falls = (batch.next_obs[:, -1] == 1) & (batch.obs[:, -1] == 0)  # into the absorbing state
        assert int(falls.sum()) == 100 and int((batch.obs[:, -1] == 1).sum()) == 100
        y_dac, y_airl = rewards.dac + gamma * v_dac, rewards.airl + gamma * v_airl  # no row stops
        q_dac, q_airl = learner.critic(batch.obs, batch.actions), learner.critic_airl(batch.obs, batch.actions)
    torch.testing.assert_close(info["losses/qf_loss_dac"], (q_dac - y_dac).pow(2).mean(1).sum())
    torch.testing.assert_close(info["losses/qf_loss_airl"], (q_airl - y_airl).pow(2).mean(1).sum())


# ---- AIRL on absorbing-state transitions, rewards at sample time -----------------------------------

def test_airl_reads_the_wrapped_transitions_with_log_pi_zero_in_the_loop(expert, falling):
    mixed = Mixed(falling, tiny())
    mixed.setup(RUN)
    e = mixed.expert_data
    assert e.obs.shape == (301 + 100, 5) and mixed.disc.obs_dim == 5 and mixed.disc_airl.obs_dim == 5
    assert e.terminated.eq(0).all()
    view = mixed.airl_batch(e)
    torch.testing.assert_close(view.obs, e.obs)
    torch.testing.assert_close(view.next_obs, e.next_obs)
    loops = e.obs[:, -1] == 1
    assert int(loops.sum()) == 100 and view.log_prob[loops].eq(0).all()  # no choice in s_a
    # elsewhere log pi is the current actor's, at the observation it acts on (indicator 0)
    torch.testing.assert_close(view.log_prob[~loops],
                               mixed.learner.actor.log_prob(e.obs[~loops], e.actions[~loops]).detach())


def test_rewards_come_from_the_current_discriminators(expert, falling):
    mixed, batch = ready(expert, falling)
    rewards = mixed.learner.reward_fn(batch)  # the stored 123 is ignored
    with torch.no_grad():
        dac_logit = mixed.disc.net(torch.cat([batch.obs, batch.actions], -1)).squeeze(-1)
    torch.testing.assert_close(rewards.dac, dac_logit)
    f = hand_f(mixed.disc_airl, batch.obs, batch.next_obs, torch.zeros(len(batch.obs)))
    torch.testing.assert_close(rewards.airl, f)  # SAC's soft backup supplies AIRL's -log pi
    loop = batch.obs[:, -1] == 1  # the absorbing state's own reward: g(s_a) + (gamma - 1) h(s_a)
    s_a = batch.obs[loop][:1]
    with torch.no_grad():
        r_abs = mixed.disc_airl.g(s_a) + (mixed.disc_airl.gamma - 1.0) * mixed.disc_airl.h(s_a)
    torch.testing.assert_close(rewards.airl[loop], r_abs.squeeze().expand(int(loop.sum())))

    mixed.after_step(1)  # one step of each discriminator: both rewards of the same batch move
    new = mixed.learner.reward_fn(batch)
    assert not torch.allclose(new.dac, rewards.dac) and not torch.allclose(new.airl, rewards.airl)
    info = mixed.learner.update(batch)  # ... and the learner trains on exactly those
    torch.testing.assert_close(info["train/reward_dac_mean"], new.dac.mean())
    torch.testing.assert_close(info["train/reward_airl_mean"], new.airl.mean())


def test_rewards_read_no_log_pi_and_one_actor_pass_scores_both_disc_minibatches(expert, falling, monkeypatch):
    mixed, batch = ready(expert, falling)
    expert_rows, policy_rows = mixed.sample_expert(32), mixed.sample_policy(32)
    ref_e, ref_p = mixed.airl_batch(expert_rows), mixed.airl_batch(policy_rows)
    view_e, view_p = mixed.airl_batches(expert_rows, policy_rows)
    assert torch.equal(view_e.log_prob, ref_e.log_prob) and torch.equal(view_p.log_prob, ref_p.log_prob)
    assert all(torch.equal(x, y) for x, y in zip(view_e[:4], expert_rows[:4]))
    assert all(torch.equal(x, y) for x, y in zip(view_p[:4], policy_rows[:4]))
    calls = []
    log_prob = mixed.learner.actor.log_prob
    monkeypatch.setattr(mixed.learner.actor, "log_prob", lambda *a: calls.append(len(a[0])) or log_prob(*a))
    mixed.learner.reward_fn(batch)  # f alone: the actor is not run on the learner's minibatch
    assert calls == []
    mixed.after_step(1)
    assert calls == [64]  # expert and policy rows of the AIRL step, in one pass


def test_both_discriminators_step_on_the_same_minibatches(expert, falling, monkeypatch):
    mixed, _ = ready(expert, falling)
    seen = {}
    for name, disc in (("dac", mixed.disc), ("airl", mixed.disc_airl)):
        def record(ex, po, g, name=name, step=disc.train_step):
            seen[name] = (ex, po)
            return step(ex, po, g)

        monkeypatch.setattr(disc, "train_step", record)
    info = mixed.after_step(1)
    (dac_e, dac_p), (airl_e, airl_p) = seen["dac"], seen["airl"]
    assert len(dac_e.obs) == len(dac_p.obs) == 32
    for wrapped, view in ((dac_e, airl_e), (dac_p, airl_p)):
        torch.testing.assert_close(view.obs, wrapped.obs)
        torch.testing.assert_close(view.actions, wrapped.actions)
        assert view.log_prob is not None
    assert {"disc/dac_expert_acc", "disc/airl_expert_acc", "disc/dac_grad_penalty", "disc/airl_loss",
            "disc/updates"} <= info.keys()
    assert mixed.disc_updates == 1


# ---- a run: folder, policy, reward, schedule, resume, determinism ----------------------------------

@pytest.fixture(scope="module")
def finished(expert, tmp_path_factory):
    """A tiny mixed run written to a run folder: (trainer, result, run_dir)."""
    run_dir = tmp_path_factory.mktemp("mixed")
    mixed = Mixed(expert, tiny(alpha=0.25))
    return mixed, mixed.train(RUN, run_dir=run_dir, progress=False), run_dir


def test_run_folder_policy_and_exported_reward(finished, expert):
    mixed, result, run_dir = finished
    config = json.loads((run_dir / "config.json").read_text())
    assert config["algo"] == "mixed" and config["algorithm"]["name"] == "mixed"
    assert config["algorithm"]["alpha"] == 0.25 and config["learner"]["hidden"] == [32, 32]
    cols = read_metrics(run_dir / "metrics.csv")
    assert {"losses/actor_loss", "losses/actor_loss_dac", "losses/actor_loss_airl", "losses/qf_loss_airl",
            "disc/dac_expert_acc", "disc/airl_expert_acc", "eval/return_mean"} <= cols.keys()
    extra = safe_torch_load(run_dir / "checkpoint.pt")["extra"]
    assert "net.0.weight" in extra["disc"]["model"] and "g.0.weight" in extra["disc_airl"]["model"]
    assert "critic_airl" in safe_torch_load(run_dir / "checkpoint.pt")["agent"]

    policy = dacairl.load_policy(result.policy_path)
    assert policy.kind == "gaussian" and policy.absorbing and policy.meta["algo"] == "mixed"
    obs = expert.obs[:5]
    expected = mixed.learner.act(torch.cat([torch.as_tensor(obs), torch.zeros(5, 1)], -1), deterministic=True)
    np.testing.assert_allclose(policy.act(obs), expected.numpy(), rtol=1e-6)

    reward = load_reward(result.extra["reward_path"])
    assert result.extra["reward_path"] == str(run_dir / "reward_g.pt")
    assert reward.state_only and reward.env_id == ENV and reward.obs_mean is None
    assert reward.absorbing and reward.obs_dim == 4  # raw observations in, the indicator appended
    assert reward.meta["algo"] == "mixed" and reward.meta["alpha"] == 0.25
    wrapped = torch.cat([torch.as_tensor(obs), torch.zeros(5, 1)], -1)
    np.testing.assert_allclose(reward(obs), mixed.disc_airl.reward_test(wrapped).detach().numpy(), rtol=1e-6)


def test_one_step_of_each_discriminator_per_env_step(finished):
    mixed, result, _ = finished
    updates = STEPS - STARTS + 1
    for disc in (mixed.disc, mixed.disc_airl):
        assert {int(s["step"]) for s in disc.optimizer.state.values()} == {updates}
    assert mixed.disc_updates == result.extra["disc_updates"] == updates
    critic_airl = set(mixed.learner.critic_airl.parameters())
    assert {int(s["step"]) for p, s in mixed.learner.critic_opt.state.items() if p in critic_airl} == {updates}


def test_resume_after_a_crash_matches_the_uninterrupted_run(expert, tmp_path):
    whole = Mixed(expert, tiny())
    whole.train(RUN, run_dir=tmp_path / "whole", progress=False)

    with pytest.raises(Crash):  # checkpointed at the first episode end after step 150, then dies
        Mixed(expert, tiny()).train(RUN, run_dir=tmp_path / "cut", progress=False, callback=crash_at(250))
    resumed = Mixed(expert, tiny())
    resumed.train(RUN, run_dir=tmp_path / "cut", resume=True, progress=False)
    for module in ("disc", "disc_airl"):
        for a, b in zip(getattr(whole, module).parameters(), getattr(resumed, module).parameters()):
            assert torch.equal(a, b), module
    for module in ("actor", "critic", "critic_airl", "critic_airl_target"):
        pairs = zip(getattr(whole.learner, module).parameters(), getattr(resumed.learner, module).parameters())
        assert all(torch.equal(a, b) for a, b in pairs), module
    assert resumed.disc_updates == whole.disc_updates
    assert read_metrics(tmp_path / "cut" / "metrics.csv")["step"] == [50, 100, 150, 200, 250, 300]
    with pytest.raises(ValueError, match="other expert data"):
        Mixed(expert, tiny(expert_size=1000)).train(RUN, run_dir=tmp_path / "cut", resume=True, progress=False)


def test_same_seed_same_actions(expert):
    obs = torch.tensor([[0.05, -0.1, 0.2, -0.3, 0.0]])

    def run(seed):
        mixed = Mixed(expert, tiny())
        mixed.train(replace(RUN, total_steps=200, seed=seed, eval_episodes=0), progress=False)
        disc_airl = [p.detach().clone() for p in mixed.disc_airl.parameters()]
        return mixed.learner.act(obs, deterministic=True), disc_airl

    (a1, d1), (a2, d2), (a3, _) = run(0), run(0), run(1)
    assert torch.equal(a1, a2) and all(torch.equal(x, y) for x, y in zip(d1, d2))
    assert not torch.equal(a1, a3)


# ---- python -m dacairl train mixed -----------------------------------------------------------------

CLI_QUICK = ["--steps", "200", "--learning-starts", "100", "--eval-every", "0", "--eval-episodes", "1",
             "--hidden", "32,32", "--no-progress"]


@pytest.fixture(scope="module")
def expert_file(expert, tmp_path_factory):
    return expert.take(np.arange(1000), expert.meta).save(tmp_path_factory.mktemp("expert") / "ip-1k.npz")


def assert_one_line_error(code, err, *needles):
    assert code == 2, err
    lines = err.strip().splitlines()
    assert "Traceback" not in err and len(lines) == 1 and lines[0].startswith("error: "), err
    for needle in needles:
        assert needle in lines[0], (needle, err)


def test_cli_help_explains_alpha():
    code, out, _ = cli(["train", "mixed", "--help"])
    assert code == 0 and "usage: python -m dacairl train mixed" in out
    text = " ".join(out.split())  # argparse wraps lines
    for words in ("--alpha A", "alpha * L_DAC + (1 - alpha) * L_AIRL", "(default 0.5)", "--expert",
                  "reward_g.pt"):
        assert words in text, words
    code, out, _ = cli(["train", "--help"])
    assert code == 0 and "mixed" in out and "DAC-regulated AIRL" in out


@pytest.mark.parametrize("alpha", ["1.5", "-0.5", "nan"])
def test_cli_alpha_outside_the_unit_interval(alpha, expert_file, tmp_path):
    code, _, err = cli(["train", "mixed", "--env", ENV, "--expert", expert_file, "--alpha", alpha,
                        "--out", tmp_path / "run", *CLI_QUICK])
    assert_one_line_error(code, err, "alpha", "[0, 1]")
    assert not (tmp_path / "run").exists()


def test_cli_train_mixed_run_and_resume(expert_file, tmp_path):
    out = tmp_path / "run"
    code, stdout, err = cli(["train", "mixed", "--env", ENV, "--expert", expert_file, "--alpha", "0.75",
                             "--out", out, "--json", *CLI_QUICK])
    assert code == 0, err
    result = json.loads(stdout.strip().splitlines()[-1])
    assert result["algo"] == "mixed" and result["steps"] == 200
    for name in ("config.json", "metrics.csv", "checkpoint.pt", "policy.pt", "result.json", "reward_g.pt"):
        assert (out / name).is_file(), name
    config = json.loads((out / "config.json").read_text())
    assert config["algorithm"]["alpha"] == 0.75 and config["algorithm"]["learner"] == "sac"
    assert config["learner"]["learning_starts"] == 100 and config["expert"]["size"] == 1000
    assert dacairl.load_policy(result["policy"]).meta["algo"] == "mixed"

    before = (out / "config.json").read_text()
    code, _, err = cli(["train", "mixed", "--env", ENV, "--expert", expert_file, "--out", out, "--resume",
                        *CLI_QUICK, "--steps", "300"])  # --alpha left at its default 0.5
    assert_one_line_error(code, err, "cannot resume", "alpha 0.75", "--alpha")
    assert (out / "config.json").read_text() == before
    code, stdout, err = cli(["train", "mixed", "--env", ENV, "--expert", expert_file, "--alpha", "0.75",
                             "--out", out, "--resume", *CLI_QUICK, "--steps", "250"])
    assert code == 0, err
    assert "trained mixed (sac, alpha 0.75)" in stdout
    assert dacairl.load_policy(out / "policy.pt").meta["steps"] == 250


def test_airl_disc_recent_gives_the_airl_discriminator_its_own_recent_minibatch(expert, falling, monkeypatch):
    with pytest.raises(ValueError, match="airl_disc_recent"):
        tiny(airl_disc_recent=0)
    mixed = Mixed(expert, tiny(airl_disc_recent=5))
    mixed.setup(RUN)
    n = 200
    obs = torch.cat([torch.arange(n, dtype=torch.float32)[:, None].expand(n, 4), torch.zeros(n, 1)], 1)
    mixed.buffer.add_batch(obs, torch.zeros(n, 1), torch.zeros(n), obs, torch.zeros(n))
    seen = {}
    for name, disc in (("dac", mixed.disc), ("airl", mixed.disc_airl)):
        monkeypatch.setattr(disc, "train_step", lambda e, p, g, name=name: seen.setdefault(name, p) and {})
    mixed.after_step(1)
    assert seen["airl"].obs[:, 0].min() >= n - 5  # the 5 newest
    assert seen["dac"].obs[:, 0].min() < n - 5  # DAC's from the whole replay
