"""The foot sensors' zero and contact levels, from samples lifted and standing.

Each cell's zero is its mean with the foot in the air; the contact threshold lies between the
largest load seen lifted and the mean load standing, with a hysteresis band the narrower foot
sets. Pure: a function of the samples.
"""

from __future__ import annotations

import statistics
from dataclasses import dataclass
from typing import Any, Sequence

from darwind.calibrate.imu import MIN_SAMPLES
from protocol.tables.fsr import FSR, LEFT_ID, RIGHT_ID

ON_FRACTION = 0.5    # "loaded" level: halfway from the lifted peak to the standing load
OFF_FRACTION = 0.25  # "lifted" level: a quarter of the way
MIN_GAP_N = 2.0      # standing must exceed the lifted peak by at least this much


@dataclass(frozen=True, slots=True)
class FootLevels:
    """One foot's measured zero and the contact levels derived from its samples."""

    zero_n: tuple[float, float, float, float]
    lifted_peak_n: float  # largest zeroed total seen with the foot in the air
    standing_n: float     # mean zeroed total standing on both feet
    on_n: float
    off_n: float


@dataclass(frozen=True, slots=True)
class FsrLevels:
    """Both feet's levels as the calibration keeps them: a threshold each, one hysteresis."""

    right: FootLevels
    left: FootLevels

    @property
    def hysteresis_n(self) -> float:
        """The narrower of the two feet's bands (the CPG has one hysteresis for both)."""
        return min(f.on_n - f.off_n for f in (self.right, self.left))

    def update(self) -> dict[str, Any]:
        """The calibration keys this result sets."""
        return {"fsr": {"load_hysteresis_n": round(self.hysteresis_n, 3), **{
            side: {"zero_n": [round(z, 3) for z in foot.zero_n],
                   "load_threshold_n": round((foot.on_n + foot.off_n) / 2, 3)}
            for side, foot in (("right", self.right), ("left", self.left))}}}


def foot_levels(lifted: Sequence[Sequence[int]], standing: Sequence[Sequence[int]], side: str,
                min_samples: int = MIN_SAMPLES, on_fraction: float = ON_FRACTION,
                off_fraction: float = OFF_FRACTION, min_gap_n: float = MIN_GAP_N) -> FootLevels:
    """Zero per cell and contact levels from raw cell samples (mN) lifted and standing."""
    for name, samples in (("lifted", lifted), ("standing", standing)):
        if len(samples) < min_samples:
            raise ValueError(f"{side} foot {name}: {len(samples)} samples; at least "
                             f"{min_samples} are needed")
    n = FSR["fsr1"].scale
    z1, z2, z3, z4 = (statistics.fmean(s[c] for s in lifted) * n for c in range(4))
    zero = (z1, z2, z3, z4)

    def total(sample: Sequence[int]) -> float:
        return sum(max(sample[c] * n - zero[c], 0.0) for c in range(4))

    peak = max(total(s) for s in lifted)
    standing_n = statistics.fmean(total(s) for s in standing)
    gap = standing_n - peak
    if gap < min_gap_n:
        raise ValueError(f"{side} foot: standing reads {standing_n:.2f} N, not clearly above the "
                         f"{peak:.2f} N seen lifted (need {min_gap_n} N more); was the foot on "
                         f"the ground, then in the air, and does board "
                         f"{RIGHT_ID if side == 'right' else LEFT_ID} answer?")
    return FootLevels(zero, peak, standing_n, peak + on_fraction * gap, peak + off_fraction * gap)
