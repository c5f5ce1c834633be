"""A replay buffer stored as one flat float tensor, so a minibatch is a single gather."""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np
import torch


class Batch(NamedTuple):
    """A minibatch of transitions (float32 tensors, leading dimension = batch)."""

    obs: torch.Tensor
    actions: torch.Tensor
    rewards: torch.Tensor
    next_obs: torch.Tensor
    #: 1.0 where the transition ended in a *true* termination (no bootstrap), else 0.0.
    terminated: torch.Tensor


def absorbing_rows(obs: torch.Tensor) -> torch.Tensor:
    """``(B,)`` bool: which rows of wrapped observations (the absorbing indicator last) are the absorbing
    state ``[0, ..., 0, 1]``."""
    return obs[:, -1] > 0.5


def real_row_mean(values: torch.Tensor, obs: torch.Tensor) -> torch.Tensor:
    """The mean of ``values`` ``(B,)`` over the rows whose wrapped observation is not the absorbing state
    (0 when every row is): how an actor loss leaves s_a out (google-research ``dac``, ``ddpg_td3.py``,
    ``_update_actor``)."""
    real = (~absorbing_rows(obs)).to(values.dtype)
    return (values * real).sum() / real.sum().clamp(min=1.0)


class ReplayBuffer:
    """FIFO replay of ``capacity`` transitions ``(s, a, r, s', terminated)``.

    Rows are ``[s | a | r | s' | terminated]`` in one ``(capacity, width)`` tensor: sampling is
    one ``index_select`` plus views, the cheapest it gets in PyTorch on a CPU.
    """

    def __init__(self, obs_dim: int, act_dim: int, capacity: int):
        if capacity < 1:
            raise ValueError(f"buffer capacity must be >= 1, got {capacity}")
        self.obs_dim, self.act_dim, self.capacity = obs_dim, act_dim, capacity
        o, a = obs_dim, act_dim
        self._slices = (slice(0, o), slice(o, o + a), slice(o + a, o + a + 1),
                        slice(o + a + 1, 2 * o + a + 1), slice(2 * o + a + 1, 2 * o + a + 2))
        self.data = torch.zeros(capacity, 2 * o + a + 2)
        self._row = np.zeros(2 * o + a + 2, dtype=np.float32)
        self.ptr = 0
        self.size = 0

    def __len__(self) -> int:
        return self.size

    def add(self, obs, action, reward: float, next_obs, terminated: bool) -> None:
        row = self._row
        s = self._slices
        row[s[0]], row[s[1]], row[s[2]], row[s[3]], row[s[4]] = obs, action, reward, next_obs, float(terminated)
        self.data[self.ptr] = torch.from_numpy(row)
        self.ptr = (self.ptr + 1) % self.capacity
        self.size = min(self.size + 1, self.capacity)

    def add_batch(self, obs, actions, rewards, next_obs, terminated) -> None:
        """Append many transitions (arrays with a leading batch dimension)."""
        rows = np.concatenate(
            [np.asarray(obs, np.float32), np.asarray(actions, np.float32),
             np.asarray(rewards, np.float32).reshape(-1, 1), np.asarray(next_obs, np.float32),
             np.asarray(terminated, np.float32).reshape(-1, 1)], axis=1)
        for start in range(0, len(rows), self.capacity):
            chunk = torch.from_numpy(rows[start:start + self.capacity])
            n = len(chunk)
            idx = (self.ptr + torch.arange(n)) % self.capacity
            self.data[idx] = chunk
            self.ptr = (self.ptr + n) % self.capacity
            self.size = min(self.size + n, self.capacity)

    def sample(self, batch_size: int, generator: torch.Generator, recent: int | None = None) -> Batch:
        """``batch_size`` transitions uniformly with replacement; from the last ``recent`` added only, if given."""
        if self.size == 0:
            raise RuntimeError("cannot sample from an empty replay buffer")
        if recent is None:
            idx = torch.randint(0, self.size, (batch_size,), generator=generator)
        else:
            if recent < 1:
                raise ValueError(f"recent must be >= 1, got {recent}")
            back = torch.randint(0, min(recent, self.size), (batch_size,), generator=generator)
            idx = (self.ptr - 1 - back) % self.capacity  # 0 steps back: the newest row
        rows = self.data.index_select(0, idx)
        s = self._slices
        return Batch(rows[:, s[0]], rows[:, s[1]], rows[:, s[2]].squeeze(-1), rows[:, s[3]], rows[:, s[4]].squeeze(-1))

    def all(self) -> Batch:
        rows = self.data[: self.size]
        s = self._slices
        return Batch(rows[:, s[0]], rows[:, s[1]], rows[:, s[2]].squeeze(-1), rows[:, s[3]], rows[:, s[4]].squeeze(-1))

    def state_dict(self) -> dict[str, Any]:
        if self.size < self.capacity:
            data = self.data[: self.size].clone()
        else:
            data = self.data.clone()
        return {"data": data, "ptr": self.ptr, "size": self.size, "capacity": self.capacity}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        if state["capacity"] != self.capacity or state["data"].shape[1] != self.data.shape[1]:
            raise ValueError("replay buffer checkpoint does not match this buffer's shape")
        self.size, self.ptr = int(state["size"]), int(state["ptr"])
        self.data[: len(state["data"])] = state["data"]
