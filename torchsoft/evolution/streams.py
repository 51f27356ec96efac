"""Per-trial random streams.

Every trial (seed) owns its own named ``torch.Generator`` streams, derived from the seed
alone. A trial therefore draws the same numbers whatever else shares its tensor batch,
and seed s gives the same initial population under every protection (docs/design.md).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import torch

STREAMS = ("init", "parents", "mutation")


def stream_seed(seed: int, stream: str) -> int:
    """A 63-bit generator seed for one named stream of one trial."""
    words = np.random.SeedSequence([seed, STREAMS.index(stream)]).generate_state(2, np.uint32)
    return (int(words[0]) << 31) ^ int(words[1])


@dataclasses.dataclass(frozen=True)
class TrialStreams:
    """Named generators, one of each per trial.

    Attributes:
        seeds: the trial seeds, in batch order.
        init, parents, mutation: [T] generators (CPU), one per trial.
    """

    seeds: tuple[int, ...]
    init: tuple[torch.Generator, ...]
    parents: tuple[torch.Generator, ...]
    mutation: tuple[torch.Generator, ...]

    @staticmethod
    def from_seeds(seeds: list[int] | tuple[int, ...]) -> TrialStreams:
        def make(stream: str) -> tuple[torch.Generator, ...]:
            return tuple(torch.Generator().manual_seed(stream_seed(s, stream)) for s in seeds)

        return TrialStreams(tuple(seeds), make("init"), make("parents"), make("mutation"))

    def state_dict(self) -> dict[str, torch.Tensor]:
        out = {"seeds": torch.tensor(self.seeds, dtype=torch.int64)}
        for name in STREAMS:
            out[name] = torch.stack([g.get_state() for g in getattr(self, name)])
        return out

    def load_state_dict(self, d: dict[str, torch.Tensor]) -> None:
        if tuple(int(s) for s in d["seeds"]) != self.seeds:
            raise ValueError(f"seed: the checkpoint holds seeds {d['seeds'].tolist()}, "
                             f"this run asks for {list(self.seeds)}")
        for name in STREAMS:
            for g, state in zip(getattr(self, name), d[name], strict=True):
                g.set_state(state.clone())
