"""One replay storage with a seed dimension, sampled independently per seed.

A seed-stacked job collects ``[S, T]`` batches (``S`` envs, one per seed). The storage keeps
transitions as rows of ``S`` (shape ``[capacity, S]``): row ``t`` holds every seed's ``t``-th
transition. TorchRL's ``RandomSampler`` would draw one row index for all seeds, so each seed's
batch would come from the same time steps; :class:`PerSeedSampler` draws ``S`` independent
index vectors instead, so seed ``i``'s batch is what a single-seed buffer would give it.
"""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer
from torchrl.data.replay_buffers.samplers import Sampler

__all__ = ["PerSeedSampler", "make_seed_replay_buffer", "seed_rows", "single_seed_buffer"]


class PerSeedSampler(Sampler):
    """Uniform sampling with replacement, ``batch_size`` rows per seed, independently per seed.

    For a storage of shape ``[capacity, S]``, returns the index ``(rows, seeds)`` with both of
    shape ``[S, batch_size]``: ``rows[i]`` are seed ``i``'s own draws, so a sample has batch
    size ``[S, batch_size]`` and ``sample[i]`` holds seed ``i``'s transitions only.

    Examples:
        >>> import torch
        >>> from tensordict import TensorDict
        >>> rb = make_seed_replay_buffer(num_seeds=2, capacity=100, batch_size=4)
        >>> seed_of = torch.tensor([[0.0, 1.0]]).expand(10, 2)  # rows of 2 seeds
        >>> _ = rb.extend(TensorDict({"seed": seed_of.unsqueeze(-1)}, [10, 2]))
        >>> batch = rb.sample()
        >>> batch.batch_size
        torch.Size([2, 4])
        >>> batch["seed"].squeeze(-1)[1].tolist()
        [1.0, 1.0, 1.0, 1.0]
    """

    def __init__(self, num_seeds: int) -> None:
        super().__init__()
        if num_seeds < 1:
            raise ValueError(f"num_seeds={num_seeds} must be >= 1.")
        self.num_seeds = int(num_seeds)

    def sample(self, storage, batch_size: int) -> tuple[tuple[torch.Tensor, torch.Tensor], dict]:
        """``batch_size`` uniform rows for every seed (with replacement, as TorchRL's ``RandomSampler``)."""
        filled = len(storage)
        if filled == 0:
            raise RuntimeError("cannot sample from an empty replay buffer: extend it first.")
        rows = torch.randint(filled, (self.num_seeds, batch_size))
        seeds = torch.arange(self.num_seeds).unsqueeze(-1).expand(self.num_seeds, batch_size)
        return (rows, seeds), {}

    # stateless beyond the global torch RNG (which checkpoints save): nothing to save or restore
    def _empty(self) -> None:
        pass

    def state_dict(self) -> dict:
        """Nothing: the draws come from the global torch RNG."""
        return {}

    def load_state_dict(self, state_dict: dict) -> None:
        """Nothing to restore."""

    def dumps(self, path) -> None:
        """Nothing to write."""

    def loads(self, path) -> None:
        """Nothing to read."""

    @property
    def ran_out(self) -> bool:
        """Never: sampling is with replacement."""
        return False


def make_seed_replay_buffer(num_seeds: int, capacity: int, batch_size: int) -> TensorDictReplayBuffer:
    """A buffer of ``capacity`` transitions per seed; ``sample()`` has batch size ``[S, batch_size]``.

    Extend it with ``[T, S]`` tensordicts (time first: ``data.transpose(0, 1)`` of a
    collector's ``[S, T]`` batch).
    """
    return TensorDictReplayBuffer(
        storage=LazyTensorStorage(capacity), sampler=PerSeedSampler(num_seeds), batch_size=batch_size
    )


def seed_rows(buffer: TensorDictReplayBuffer, index: int) -> TensorDictBase:
    """Seed ``index``'s filled rows, in storage order (``[len(buffer)]``)."""
    return buffer.storage._storage[: len(buffer), index]


def single_seed_buffer(buffer: TensorDictReplayBuffer, index: int, batch_size: int) -> TensorDictReplayBuffer:
    """Seed ``index``'s transitions as an ordinary single-seed buffer (a copy, same capacity and cursor).

    What a single-seed run with that seed would hold, so that its checkpoint is a single-seed
    checkpoint: ``CheckpointManager`` saves it as it saves any run's buffer.
    """
    single = TensorDictReplayBuffer(storage=LazyTensorStorage(buffer.storage.max_size), batch_size=batch_size)
    if len(buffer):
        single.extend(seed_rows(buffer, index).clone())
    single._writer.load_state_dict(buffer._writer.state_dict())
    return single
