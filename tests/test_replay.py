"""Tests of dacairl.learners.replay.ReplayBuffer."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from dacairl.learners.replay import Batch, ReplayBuffer, absorbing_rows, real_row_mean

OBS, ACT = 3, 2


def _transition(i):
    obs = np.full(OBS, i, dtype=np.float32)
    act = np.full(ACT, -i, dtype=np.float32)
    return obs, act, float(10 * i), obs + 0.5, i % 3 == 0


def _filled(n, capacity):
    buf = ReplayBuffer(OBS, ACT, capacity)
    for i in range(n):
        buf.add(*_transition(i))
    return buf


def test_add_and_sample_shapes():
    buf = _filled(5, 10)
    assert len(buf) == 5 and buf.ptr == 5
    batch = buf.sample(7, torch.Generator().manual_seed(0))
    assert isinstance(batch, Batch)
    assert batch.obs.shape == (7, OBS) and batch.next_obs.shape == (7, OBS)
    assert batch.actions.shape == (7, ACT)
    assert batch.rewards.shape == (7,) and batch.terminated.shape == (7,)
    assert all(t.dtype == torch.float32 for t in batch)
    # every sampled row is a consistent stored transition
    i = batch.obs[:, 0]
    torch.testing.assert_close(batch.actions, -i[:, None].expand(7, ACT))
    torch.testing.assert_close(batch.rewards, 10 * i)
    torch.testing.assert_close(batch.next_obs, batch.obs + 0.5)
    torch.testing.assert_close(batch.terminated, (i.long() % 3 == 0).float())
    assert i.max() < 5  # never samples unfilled rows


def test_all_returns_stored_rows_in_order():
    buf = _filled(4, 10)
    b = buf.all()
    torch.testing.assert_close(b.obs[:, 0], torch.arange(4.0))
    torch.testing.assert_close(b.rewards, torch.tensor([0.0, 10.0, 20.0, 30.0]))
    torch.testing.assert_close(b.terminated, torch.tensor([1.0, 0.0, 0.0, 1.0]))


def test_fifo_wrap_around():
    buf = _filled(7, 4)  # transitions 0..6 into capacity 4: keeps 3, 4, 5, 6
    assert len(buf) == 4 and buf.ptr == 3
    stored = sorted(buf.all().obs[:, 0].tolist())
    assert stored == [3.0, 4.0, 5.0, 6.0]
    # physical layout: slot ptr-1 holds the newest
    assert buf.data[buf.ptr - 1, 0] == 6.0 and buf.data[buf.ptr, 0] == 3.0
    samples = buf.sample(1000, torch.Generator().manual_seed(0)).obs[:, 0]
    assert set(samples.tolist()) == {3.0, 4.0, 5.0, 6.0}


@pytest.mark.parametrize("n, capacity, recent, expected", [
    (5, 10, 2, {3.0, 4.0}),             # not yet full
    (7, 4, 2, {5.0, 6.0}),              # wrapped
    (6, 4, 3, {3.0, 4.0, 5.0}),         # wrapped, and the three newest straddle the end of the tensor
    (5, 10, 50, {0.0, 1.0, 2.0, 3.0, 4.0}),  # more than stored: all of it
])
def test_sample_from_the_most_recent_transitions(n, capacity, recent, expected):
    buf = _filled(n, capacity)
    samples = buf.sample(2000, torch.Generator().manual_seed(0), recent=recent).obs[:, 0]
    assert set(samples.tolist()) == expected
    with pytest.raises(ValueError, match="recent"):
        buf.sample(1, torch.Generator(), recent=0)


@pytest.mark.parametrize("n, capacity, start", [(5, 10, 0), (5, 10, 8), (13, 4, 1), (8, 4, 0)])
def test_add_batch_equals_repeated_add(n, capacity, start):
    a, b = _filled(start, capacity), _filled(start, capacity)
    rows = [_transition(100 + i) for i in range(n)]
    for r in rows:
        a.add(*r)
    b.add_batch(np.stack([r[0] for r in rows]), np.stack([r[1] for r in rows]),
                np.array([r[2] for r in rows]), np.stack([r[3] for r in rows]), np.array([r[4] for r in rows]))
    assert (a.ptr, a.size) == (b.ptr, b.size)
    torch.testing.assert_close(a.data, b.data)


def test_state_dict_round_trip():
    for n in (3, 9):  # partially filled and wrapped
        buf = _filled(n, 5)
        state = buf.state_dict()
        new = ReplayBuffer(OBS, ACT, 5)
        new.load_state_dict(state)
        assert (new.ptr, new.size) == (buf.ptr, buf.size)
        torch.testing.assert_close(new.all().obs, buf.all().obs)
        g1, g2 = torch.Generator().manual_seed(3), torch.Generator().manual_seed(3)
        for x, y in zip(buf.sample(16, g1), new.sample(16, g2)):
            torch.testing.assert_close(x, y)
        # the saved state is a copy, not a view of the live buffer
        saved = state["data"].clone()
        buf.data.zero_()
        assert torch.equal(state["data"], saved)


def test_state_dict_survives_torch_save(tmp_path):
    buf = _filled(6, 8)
    torch.save(buf.state_dict(), tmp_path / "b.pt")
    new = ReplayBuffer(OBS, ACT, 8)
    new.load_state_dict(torch.load(tmp_path / "b.pt", weights_only=True))
    torch.testing.assert_close(new.data, buf.data)


def test_load_state_dict_shape_mismatch():
    state = _filled(3, 5).state_dict()
    with pytest.raises(ValueError, match="does not match"):
        ReplayBuffer(OBS, ACT, 6).load_state_dict(state)
    with pytest.raises(ValueError, match="does not match"):
        ReplayBuffer(OBS + 1, ACT, 5).load_state_dict(state)


def test_sampling_reproducible_with_generator():
    buf = _filled(50, 64)
    b1 = buf.sample(32, torch.Generator().manual_seed(7))
    b2 = buf.sample(32, torch.Generator().manual_seed(7))
    for x, y in zip(b1, b2):
        assert torch.equal(x, y)
    b3 = buf.sample(32, torch.Generator().manual_seed(8))
    assert not torch.equal(b1.obs, b3.obs)
    # the global RNG is not used
    torch.manual_seed(0)
    before = torch.get_rng_state()
    buf.sample(32, torch.Generator().manual_seed(7))
    assert torch.equal(before, torch.get_rng_state())


def test_empty_buffer_errors():
    buf = ReplayBuffer(OBS, ACT, 4)
    with pytest.raises(RuntimeError, match="empty"):
        buf.sample(2, torch.Generator())
    with pytest.raises(ValueError, match="capacity"):
        ReplayBuffer(OBS, ACT, 0)


def test_real_row_mean_leaves_the_absorbing_state_out():
    obs = torch.tensor([[0.3, -1.0, 0.0], [0.0, 0.0, 1.0], [2.0, 0.5, 0.0], [0.0, 0.0, 1.0]])
    values = torch.tensor([1.0, 100.0, 3.0, -50.0])
    assert absorbing_rows(obs).tolist() == [False, True, False, True]
    assert real_row_mean(values, obs).item() == 2.0  # (1 + 3) / 2
    only_loops = real_row_mean(values[[1, 3]], obs[[1, 3]])
    assert only_loops.item() == 0.0 and torch.isfinite(only_loops)  # no real row: 0, not NaN
