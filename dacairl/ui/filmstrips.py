"""Filmstrips of the shipped policies: what the results explorer shows beside each run's curves.

A filmstrip is one deterministic episode of a shipped policy (its mean action) on hardcore terrain seed 42
(normal terrain seed 42 where the environment has no hardcore variant), six evenly spaced frames side by
side, downscaled to a PNG of a few tens of kB in ``assets/results/frames/<run_id>.png``. The PNG's text
fields hold the episode's return, length and ending, and the SHA-256 of the policy file it filmed, so a
re-published policy shows as stale. Making them takes a few seconds per policy::

    python -m dacairl frames
"""

from __future__ import annotations

import hashlib
import io
import os
import time
from pathlib import Path
from typing import Any, Callable

import numpy as np

from dacairl.envs import HARDCORE_SEEDS, env_info, filmstrip, make_env
from dacairl.io import atomic_write_bytes
from dacairl.lab.records import read_records
from dacairl.lab.results import RESULTS_DIR
from dacairl.policy import load_policy

#: The terrain seed every filmstrip is filmed on (the first of the paper's Table 1 seeds).
FILMSTRIP_SEED: int = HARDCORE_SEEDS[0]
#: Frames per filmstrip, the episode steps between two kept candidate frames, and the downscaling.
FILMSTRIP_FRAMES = 6
FILMSTRIP_EVERY = 10
FILMSTRIP_SCALE = 0.25
#: The command that makes missing filmstrips (``make_filmstrips``).
FILMSTRIP_COMMAND = "python -m dacairl frames"


def frames_path(run_id: str, results_dir: str | os.PathLike | None = None) -> Path:
    """``assets/results/frames/<run_id>.png`` (a pipeline arm's run id ``<pipeline>/<arm>`` makes a folder)."""
    return Path(results_dir or RESULTS_DIR) / "frames" / f"{run_id}.png"


def file_sha256(path: Path) -> str:
    """The SHA-256 of a file (a filmstrip records the one of the policy it filmed)."""
    return hashlib.sha256(path.read_bytes()).hexdigest()


def film_episode(policy, env_id: str, hardcore: bool, seed: int = FILMSTRIP_SEED, n: int = FILMSTRIP_FRAMES,
                 every: int = FILMSTRIP_EVERY, scale: float = FILMSTRIP_SCALE) -> tuple[np.ndarray, dict[str, Any]]:
    """One deterministic episode of ``policy`` on ``env_id`` (terrain seed ``seed``): a filmstrip of ``n``
    evenly spaced frames (``dacairl.envs.filmstrip``), each downscaled by ``scale``, and the episode's facts.

    A frame is rendered every ``every`` steps and at the last step (a candidate of the strip), and shrunk at
    once, so a 2,000-step episode holds a few MB of frames, not 1.4 GB. The facts: return, length, the
    steps of the strip's frames, and how it ended ('fell' where BipedalWalker's last reward is -100,
    'terminated', or 'time limit').
    """
    from PIL import Image

    def shrink(frame: np.ndarray) -> np.ndarray:
        image = Image.fromarray(frame)
        size = (max(1, round(image.width * scale)), max(1, round(image.height * scale)))
        return np.asarray(image.resize(size, Image.Resampling.LANCZOS))

    env = make_env(env_id, hardcore=hardcore, render=True)
    try:
        obs, _ = env.reset(seed=seed)
        frames, steps = [shrink(env.render())], [0]
        total, t, reward, terminated = 0.0, 0, 0.0, False
        while True:
            obs, reward, terminated, truncated, _ = env.step(policy.act(obs, deterministic=True))
            total += float(reward)
            t += 1
            if terminated or truncated or t % every == 0:
                frames.append(shrink(env.render()))
                steps.append(t)
            if terminated or truncated:
                break
    finally:
        env.close()
    chosen = np.linspace(0, len(frames) - 1, n).round().astype(int)
    ending = ("fell" if terminated and env_id == "BipedalWalker-v3" and reward == -100
              else "terminated" if terminated else "time limit")
    return filmstrip(frames, n=n), {"return": total, "length": t, "ending": ending,
                                    "frame_steps": [steps[i] for i in chosen]}


def _png_with_text(strip: np.ndarray, text: dict[str, str]) -> bytes:
    from PIL import Image, PngImagePlugin

    info = PngImagePlugin.PngInfo()
    for key, value in text.items():
        info.add_text(key, value)
    buf = io.BytesIO()
    Image.fromarray(strip).save(buf, format="PNG", optimize=True, pnginfo=info)
    return buf.getvalue()


def read_filmstrip(path: str | os.PathLike) -> tuple[bytes, dict[str, str]]:
    """A filmstrip's PNG bytes and its text fields (run_id, policy_sha256, terrain, seed, return, ...)."""
    from PIL import Image

    data = Path(path).read_bytes()
    with Image.open(io.BytesIO(data)) as image:
        text = dict(getattr(image, "text", {}) or {})
    return data, text


def shipped_records(results_dir: str | os.PathLike | None = None) -> list[dict[str, Any]]:
    """Every published record with a shipped policy, in file order of ``assets/results/*.jsonl``."""
    root = Path(results_dir or RESULTS_DIR)
    return [r for path in sorted(root.glob("*.jsonl")) for r in read_records(path)
            if (r.get("shipped") or {}).get("policy")]


def make_filmstrips(results_dir: str | os.PathLike | None = None, only: Callable[[dict], bool] | None = None,
                    force: bool = False, progress: bool = True) -> dict[str, str]:
    """Film every shipped policy (``only(record)`` true, if given) to ``frames/<run_id>.png``.

    Deterministic: the policy's mean action, terrain seed ``FILMSTRIP_SEED``, one torch thread. A
    filmstrip whose recorded policy hash matches the shipped policy is kept (``force`` films it again).
    Returns ``{run_id: 'made' | 'kept'}``.
    """
    import torch

    root = Path(results_dir or RESULTS_DIR)
    done: dict[str, str] = {}
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        for record in shipped_records(root):
            if only is not None and not only(record):
                continue
            run_id, policy_file = record["run_id"], root / record["shipped"]["policy"]
            out, sha = frames_path(run_id, root), file_sha256(policy_file)
            if not force and out.exists() and read_filmstrip(out)[1].get("policy_sha256") == sha:
                done[run_id] = "kept"
                continue
            hardcore = env_info(record["env_id"]).has_hardcore
            t0 = time.perf_counter()
            strip, facts = film_episode(load_policy(policy_file), record["env_id"], hardcore)
            text = {"run_id": run_id, "policy": record["shipped"]["policy"], "policy_sha256": sha,
                    "env_id": record["env_id"], "terrain": "hardcore" if hardcore else "normal",
                    "seed": str(FILMSTRIP_SEED), "return": f"{facts['return']:.1f}", "length": str(facts["length"]),
                    "ending": facts["ending"], "frame_steps": " ".join(map(str, facts["frame_steps"])),
                    "command": FILMSTRIP_COMMAND}
            out.parent.mkdir(parents=True, exist_ok=True)
            atomic_write_bytes(out, _png_with_text(strip, text))
            done[run_id] = "made"
            if progress:
                print(f"{run_id}: return {facts['return']:.1f}, {facts['length']} steps ({facts['ending']}), "
                      f"{out.stat().st_size // 1024} kB in {time.perf_counter() - t0:.1f} s", flush=True)
    finally:
        torch.set_num_threads(threads)
    return done


def unfilmed_policies() -> list[str]:
    """Run ids of shipped policies whose filmstrip in assets/results/frames/ is missing or of another policy."""
    out = []
    for record in shipped_records():
        frames = frames_path(record["run_id"])
        sha = file_sha256(RESULTS_DIR / record["shipped"]["policy"])
        if not frames.exists() or read_filmstrip(frames)[1].get("policy_sha256") != sha:
            out.append(record["run_id"])
    return out
