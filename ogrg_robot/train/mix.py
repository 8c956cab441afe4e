"""Fine-tuning on a few new samples (a lab's trials) with simulated data mixed in, so the model does not forget.

``Mix(dirs, ratio)``: ``ratio`` of every epoch's samples come from the simulated scenes in ``dirs``, the rest are
the new samples, each once. The simulated items are a fixed draw (seeded) from their set, with repeats only where
the set is smaller than the share asks; the engine's sampler then shuffles the two together.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from torch.utils.data import Dataset

from ogrg_robot.errors import OgrgError


@dataclass(frozen=True)
class Mix:
    dirs: list[Path]  # folders of simulated scenes (`ogrg collect`)
    ratio: float  # the share of each epoch drawn from them, in [0, 1)

    def __post_init__(self) -> None:
        if not 0.0 <= self.ratio < 1.0:
            raise OgrgError(f"--mix-ratio is the share of simulated samples, in [0, 1): got {self.ratio}")

    def around(self, primary: Dataset, simulated: Dataset, seed: int) -> Dataset:
        return MixedDataset(primary, simulated, self.ratio, seed)


class MixedDataset(Dataset):
    """``primary``'s items, each once, then ``len(primary) * ratio / (1 - ratio)`` items of ``secondary``."""

    def __init__(self, primary: Dataset, secondary: Dataset, ratio: float, seed: int) -> None:
        self.primary, self.secondary = primary, secondary
        n_primary, n_secondary = len(primary), len(secondary)  # type: ignore[arg-type]
        want = int(round(n_primary * ratio / (1.0 - ratio)))
        rng = np.random.default_rng([seed, 20])
        picks = rng.permutation(n_secondary)
        if want > n_secondary:  # fewer simulated samples than the share asks: repeat them
            picks = np.concatenate([picks, rng.integers(0, n_secondary, want - n_secondary)])
        self.n_primary = n_primary
        self.picks = picks[:want]

    @property
    def simulated_share(self) -> float:
        return len(self.picks) / len(self)

    def __len__(self) -> int:
        return self.n_primary + len(self.picks)

    def __getitem__(self, i: int):
        if i < self.n_primary:
            return self.primary[i]
        return self.secondary[int(self.picks[i - self.n_primary])]
