"""The user's own neutral pose, learned at the start of a session and on "recentre".

A new user is not a training subject: their resting head sits at its own COG, intercept
and eigenspace distances. For the first ``seconds`` of a session (``policy.neutral_seconds``
of the bundle) the runtime collects the per-frame features of every frame where the face
was found, and takes their per-feature median as the neutral vector that
``core.decision.decide(..., neutral=...)`` judges motion against. Until it has enough
frames, the loop commands stop (reason ``"calibrating"``). A recentre request clears it
and starts again; the user holds their head still, looking ahead, for those seconds.
"""

from __future__ import annotations

import math
import warnings

import numpy as np


class NeutralPose:
    """Collects ``seconds`` x ``rate`` good frames, then holds their per-feature median."""

    def __init__(self, seconds: float, rate: float) -> None:
        if seconds < 0:
            raise ValueError(f"neutral seconds {seconds} must be >= 0")
        self.needed = int(math.ceil(seconds * rate))
        self._samples: list[np.ndarray] = []
        self.value: np.ndarray | None = None
        self.spread: np.ndarray | None = None
        self.sessions = 0

    @property
    def enabled(self) -> bool:
        return self.needed > 0

    @property
    def ready(self) -> bool:
        """True when no neutral is wanted or it has been learned."""
        return not self.enabled or self.value is not None

    @property
    def progress(self) -> tuple[int, int]:
        return len(self._samples), self.needed

    def recentre(self) -> None:
        """Forget the neutral pose and learn it again from the next frames."""
        self._samples.clear()
        self.value = None
        self.spread = None

    def update(self, features: np.ndarray | None) -> bool:
        """Add one frame's features (None = no face: not counted); True when the neutral is ready."""
        if self.ready:
            return True
        if features is not None:
            self._samples.append(np.asarray(features, dtype=np.float64))
        if len(self._samples) >= self.needed:
            stack = np.stack(self._samples)
            with warnings.catch_warnings():  # a feature the bundle lacks is NaN in every frame
                warnings.simplefilter("ignore", RuntimeWarning)
                self.value = np.nanmedian(stack, axis=0)
                self.spread = np.nanmedian(np.abs(stack - self.value), axis=0)
            self._samples.clear()
            self.sessions += 1
        return self.ready
