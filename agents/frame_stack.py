"""The last k observations as one policy input: oldest first, zeros before the first. This is how
SB3's ``VecFrameStack`` (train.py's ``frame_stack: k``) showed the episodes to a policy in
training, so the starters that run such a policy (agents/ppo.py, the DAgger student in
agents/imitation.py) feed it the same way, one observation at a time."""

from __future__ import annotations

import numpy as np


class FrameStack:
    """``push(obs)`` returns the stack after obs: the last k observations of ``size`` values."""

    def __init__(self, size: int, k: int) -> None:
        self.size, self.k = size, k
        self.reset()

    def reset(self) -> None:
        """A new episode: nothing seen yet (zeros)."""
        self.buf = np.zeros(self.size * self.k, dtype=np.float32)

    def push(self, obs: np.ndarray) -> np.ndarray:
        """The stack with obs as its newest frame (obs keeps its dtype: the caller casts)."""
        self.buf = np.concatenate([self.buf[self.size:], obs.reshape(-1)])
        return self.buf
