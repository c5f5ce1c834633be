"""The off-policy training loop shared by SAC, TD3 and DAC: env steps, replay, updates, evaluation,
metrics, checkpoints and resume.

One loop iteration = one env step + one learner update (after ``learning_starts``) + optional
``after_step`` work (DAC's discriminator update). With ``absorbing=True`` the loop stores transitions
in the absorbing-state representation of ``dacairl.envs`` (true terminations only).
"""

from __future__ import annotations

import random
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Callable, Protocol

import numpy as np
import torch
from tqdm.auto import tqdm

from dacairl.envs import HARDCORE_SEEDS, absorbing_state, env_info, make_env
from dacairl.evaluate import EVAL_SEED_BASE, evaluate, train_reset_seed
from dacairl.io import MetricsCSV, atomic_write_json, atomic_torch_save, provenance, safe_torch_load
from dacairl.policy import save_policy
from dacairl.learners.replay import ReplayBuffer


@dataclass
class RunConfig:
    """What to train on and for how long; how often to evaluate, log and checkpoint."""

    env_id: str = "BipedalWalker-v3"
    """Environment id (see ``dacairl.envs.SUPPORTED_ENVS``)."""
    hardcore: bool = False
    """Train on BipedalWalker hardcore terrain (the paper trains on normal terrain)."""
    total_steps: int = 500_000
    """Environment steps to train for."""
    seed: int = 0
    """Seed of networks, replay sampling, exploration and training episodes."""
    eval_every: int = 20_000
    """Evaluate the deterministic policy every this many env steps (0: only at the end)."""
    eval_episodes: int = 10
    """Episodes per evaluation (seeds disjoint from training episodes); 0 disables evaluation."""
    eval_hardcore: bool = False
    """Also evaluate on the hardcore terrain seeds of the paper's Table 1 (BipedalWalker only)."""
    checkpoint_every: int = 25_000
    """Write a resumable checkpoint every this many env steps (needs a run directory)."""
    log_every: int = 1_000
    """Write a metrics row every this many env steps."""
    threads: int = 1
    """torch CPU threads (1 per process when running two processes on two cores)."""


class OffPolicyAgent(Protocol):
    kind: str
    actor: torch.nn.Module
    config: Any

    def act(self, obs: torch.Tensor, deterministic: bool = False) -> torch.Tensor: ...
    def update(self, batch) -> dict[str, torch.Tensor]: ...
    def state_dict(self) -> dict: ...
    def load_state_dict(self, state: dict) -> None: ...


@dataclass
class TrainResult:
    """What a training run returns."""

    steps: int
    wall_time_s: float
    history: list[dict[str, Any]]
    final_eval: dict[str, Any] | None = None
    best_eval_mean: float | None = None
    policy_path: str | None = None
    best_policy_path: str | None = None
    extra: dict[str, Any] = field(default_factory=dict)


def _numeric(row: dict[str, Any]) -> dict[str, Any]:
    """A metrics row read back from CSV, with its values as numbers (``step`` as int)."""
    return {k: int(float(v)) if k == "step" else float(v) for k, v in row.items()}


def seed_everything(seed: int) -> None:
    random.seed(seed)
    np.random.seed(seed % 2**32)
    torch.manual_seed(seed)


class AgentPolicy:
    """Adapter: an agent's actor as ``act(obs_batch, deterministic)`` on raw env observations."""

    def __init__(self, agent: OffPolicyAgent, absorbing: bool):
        self.agent, self.absorbing = agent, absorbing

    def act(self, obs: np.ndarray, deterministic: bool = True) -> np.ndarray:
        t = torch.as_tensor(np.asarray(obs, dtype=np.float32))
        if self.absorbing:
            t = torch.cat([t, torch.zeros(t.shape[:-1] + (1,))], dim=-1)
        return self.agent.act(t, deterministic=deterministic).numpy()


def export_policy(agent: OffPolicyAgent, path: Path, env_id: str, absorbing: bool, meta: dict) -> Path:
    info = env_info(env_id)
    return save_policy(
        path, agent.actor, kind=agent.kind, obs_dim=info.obs_dim, act_dim=info.act_dim,
        hidden=agent.config.hidden, low=agent.low, high=agent.high, absorbing=absorbing,
        meta={"env_id": env_id, **meta},
    )


def evaluation_row(policy, run: RunConfig) -> tuple[dict[str, float], dict[str, Any]]:
    """Evaluate ``policy`` as the training loops do: ``eval/*`` metrics and the full result record.

    Normal terrain on ``run.eval_episodes`` evaluation seeds; with ``run.eval_hardcore`` (BipedalWalker)
    also the paper's four hardcore terrain seeds.
    """
    ev = evaluate(policy, run.env_id, episodes=run.eval_episodes, seed=EVAL_SEED_BASE)
    row = {"eval/return_mean": ev.mean, "eval/return_std": ev.std, "eval/length_mean": ev.mean_length}
    record = ev.to_dict()
    if run.eval_hardcore and env_info(run.env_id).has_hardcore:
        hc = evaluate(policy, run.env_id, hardcore=True, seeds=HARDCORE_SEEDS)
        row["eval/hardcore_return_mean"] = hc.mean
        record["hardcore"] = hc.to_dict()
    return row, record


def finish_run(run_dir: Path | None, algo: str, step: int, wall: float, history: list[dict[str, Any]],
               final_eval: dict[str, Any] | None, best_mean: float | None, policy_path: Path | None) -> TrainResult:
    """Write ``run_dir/result.json`` (if there is a run folder) and return the run's ``TrainResult``."""
    best_path = None
    if run_dir:
        best_path = run_dir / "policy_best.pt" if (run_dir / "policy_best.pt").exists() else None
        atomic_write_json(run_dir / "result.json", {
            "algo": algo, "steps": step, "wall_time_s": wall, "final_eval": final_eval,
            "best_eval_mean": best_mean, "provenance": provenance(),
        })
    return TrainResult(step, wall, history, final_eval, best_mean,
                       str(policy_path) if policy_path else None, str(best_path) if best_path else None)


def write_config(run_dir: Path, step: int, record: dict[str, Any]) -> None:
    """Write run_dir/config.json; a resumed run keeps the original record and appends a segment."""
    path = run_dir / "config.json"
    if step > 0 and path.exists():
        import json

        old = json.loads(path.read_text())
        old.setdefault("resumed", []).append({"at_step": step, "run": record["run"], "provenance": provenance()})
        atomic_write_json(path, old)
    else:
        atomic_write_json(path, {**record, "provenance": provenance()})


def train_off_policy(
    agent: OffPolicyAgent,
    run: RunConfig,
    buffer: ReplayBuffer,
    *,
    run_dir: str | Path | None = None,
    resume: bool = False,
    absorbing: bool = False,
    after_step: Callable[[int], dict[str, torch.Tensor]] | None = None,
    extra_state: tuple[Callable[[], dict], Callable[[dict], None]] | None = None,
    progress: bool = True,
    callback: Callable[[int, dict[str, Any]], None] | None = None,
    algo: str = "sac",
    config_record: dict[str, Any] | None = None,
) -> TrainResult:
    """Train ``agent`` for ``run.total_steps`` env steps.

    | argument      | meaning |
    |---|---|
    | agent         | SAC or TD3 learner (optionally with a reward hook) |
    | run           | ``RunConfig`` |
    | buffer        | the policy replay buffer (sized for obs + indicator when ``absorbing``) |
    | run_dir       | writes config.json, metrics.csv, checkpoint.pt, policy.pt, policy_best.pt |
    | resume        | continue from ``run_dir/checkpoint.pt`` if it exists |
    | absorbing     | store transitions in the absorbing-state representation (DAC) |
    | after_step    | ``after_step(step) -> metrics``, called after each update (DAC: discriminator) |
    | extra_state   | ``(get, set)`` of additional state to checkpoint (e.g. the discriminator) |
    | progress      | show a tqdm bar |
    | callback      | ``callback(step, metrics)`` after each metrics row (widgets, notebooks) |
    """
    if run.total_steps < 1:
        raise ValueError(f"total_steps must be >= 1, got {run.total_steps}")
    torch.set_num_threads(run.threads)
    info = env_info(run.env_id)
    cfg = agent.config
    run_dir = Path(run_dir) if run_dir is not None else None
    ckpt_path = run_dir / "checkpoint.pt" if run_dir else None

    # Exploration noise uses the global torch RNG: seed it here so a run depends on run.seed alone.
    torch.manual_seed(run.seed)
    generator = torch.Generator().manual_seed(run.seed)
    np_rng = np.random.default_rng(run.seed)
    step, episodes, wall_before, best_mean = 0, 0, 0.0, None
    if resume and ckpt_path is not None and ckpt_path.exists():
        ckpt = safe_torch_load(ckpt_path)
        agent.load_state_dict(ckpt["agent"])
        buffer.load_state_dict(ckpt["buffer"])
        generator.set_state(ckpt["generator"])
        torch.set_rng_state(ckpt["torch_rng"])
        np_rng = np.random.default_rng(ckpt["np_seed_seq"])
        step, episodes, wall_before = ckpt["step"], ckpt["episodes"], ckpt["wall_time_s"]
        best_mean = ckpt["best_mean"]
        if extra_state is not None:
            extra_state[1](ckpt["extra"])
    metrics = MetricsCSV(run_dir / "metrics.csv", resume_step=step if step else None) if run_dir else None
    if run_dir:
        write_config(run_dir, step, {"algo": algo, "run": asdict(run), "learner": asdict(cfg), **(config_record or {})})

    def save_checkpoint() -> None:
        nonlocal np_rng
        if ckpt_path is None:
            return
        # Re-seed the exploration stream from itself so a resumed run continues exactly as this one does.
        np_seed = int(np_rng.integers(2**62))
        np_rng = np.random.default_rng(np_seed)
        atomic_torch_save(ckpt_path, {
            "agent": agent.state_dict(), "buffer": buffer.state_dict(), "generator": generator.get_state(),
            "torch_rng": torch.get_rng_state(), "np_seed_seq": np_seed,
            "step": step, "episodes": episodes, "wall_time_s": wall_before + time.perf_counter() - t0,
            "best_mean": best_mean, "extra": extra_state[0]() if extra_state else {},
        })

    # Training episodes reset with train_reset_seed(run.seed, episode): never an evaluation seed.
    env = make_env(run.env_id, hardcore=run.hardcore)
    obs, _ = env.reset(seed=train_reset_seed(run.seed, episodes))
    absorbing_obs = absorbing_state(info.obs_dim)
    policy = AgentPolicy(agent, absorbing)
    ep_return, ep_len = 0.0, 0
    window_returns: list[float] = []
    window_lengths: list[int] = []
    history: list[dict[str, Any]] = [_numeric(r) for r in metrics.rows] if metrics else []
    last_info: dict[str, torch.Tensor] = {}
    final_eval = None
    t0 = time.perf_counter()
    t_window, step_window = t0, step
    checkpoint_due = False
    bar = tqdm(total=run.total_steps, initial=step, disable=not progress, desc=f"{algo} {run.env_id}",
               unit="step", dynamic_ncols=True)
    low, high = np.asarray(agent.low), np.asarray(agent.high)

    def to_input(o: np.ndarray) -> np.ndarray:
        o = np.asarray(o, dtype=np.float32)
        return np.append(o, np.float32(0.0)) if absorbing else o

    # A stop from outside (Ctrl-C, the widget's Stop button) still closes the env and the progress bar.
    with env, bar:
        while step < run.total_steps:
            # ---- act and step the environment ---------------------------------------------------
            if step < cfg.learning_starts:
                action = np_rng.uniform(low, high).astype(np.float32)
            else:
                action = agent.act(torch.from_numpy(to_input(obs)).unsqueeze(0))[0].numpy()
            next_obs, reward, terminated, truncated, _ = env.step(action)
            ep_return += float(reward)
            ep_len += 1
            if absorbing:
                # A true termination leads to the absorbing state, which loops to itself with the
                # zero action; truncation is an ordinary transition. Nothing is masked afterwards.
                if terminated:
                    buffer.add(to_input(obs), action, float(reward), absorbing_obs, False)
                    buffer.add(absorbing_obs, np.zeros_like(action), 0.0, absorbing_obs, False)
                else:
                    buffer.add(to_input(obs), action, float(reward), to_input(next_obs), False)
            else:
                buffer.add(obs, action, float(reward), next_obs, bool(terminated))
            obs = next_obs
            step += 1
            episode_ended = bool(terminated or truncated)
            if episode_ended:
                window_returns.append(ep_return)
                window_lengths.append(ep_len)
                episodes += 1
                obs, _ = env.reset(seed=train_reset_seed(run.seed, episodes))
                ep_return, ep_len = 0.0, 0

            # ---- learn -----------------------------------------------------------------------------
            if step >= cfg.learning_starts:
                last_info = agent.update(buffer.sample(cfg.batch_size, generator))
                if after_step is not None:
                    last_info.update(after_step(step))

            # ---- log, evaluate, checkpoint ------------------------------------------------------
            do_eval = run.eval_episodes > 0 and (
                (run.eval_every and step % run.eval_every == 0) or step == run.total_steps)
            if step % run.log_every == 0 or do_eval:
                now = time.perf_counter()
                row: dict[str, Any] = {k: float(v) for k, v in last_info.items()}
                row["charts/SPS"] = (step - step_window) / max(now - t_window, 1e-9)
                row["charts/episodes"] = episodes
                if window_returns:
                    row["charts/episodic_return"] = float(np.mean(window_returns))
                    row["charts/episodic_length"] = float(np.mean(window_lengths))
                t_window, step_window = now, step
                window_returns, window_lengths = [], []
                if do_eval:
                    eval_row, final_eval = evaluation_row(policy, run)
                    row.update(eval_row)
                    mean = eval_row["eval/return_mean"]
                    if best_mean is None or mean > best_mean:
                        best_mean = mean
                        if run_dir:
                            export_policy(agent, run_dir / "policy_best.pt", run.env_id, absorbing,
                                          {"algo": algo, "steps": step, "seed": run.seed, "eval_return_mean": mean})
                    bar.set_postfix(eval=f"{mean:.1f}")
                row["time/wall_s"] = wall_before + now - t0
                history.append({"step": step, **row})
                if metrics:
                    metrics.log(step, row)
                if callback is not None:
                    callback(step, row)
            if run_dir and run.checkpoint_every and step % run.checkpoint_every == 0:
                checkpoint_due = True
            # The env's in-progress episode cannot be saved, so a due checkpoint waits for the episode to end:
            # a resumed run then starts the next episode exactly as the uninterrupted run does.
            if checkpoint_due and episode_ended and step < run.total_steps:
                save_checkpoint()
                checkpoint_due = False
            bar.update(1)
    wall = wall_before + time.perf_counter() - t0
    policy_path = None
    if run_dir:
        policy_path = export_policy(agent, run_dir / "policy.pt", run.env_id, absorbing,
                                    {"algo": algo, "steps": step, "seed": run.seed})
        save_checkpoint()
    return finish_run(run_dir, algo, step, wall, history, final_eval, best_mean, policy_path)
