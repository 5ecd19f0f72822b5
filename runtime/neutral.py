"""The user's own neutral pose, learned at the start of a session and on "recentre".

A new user is not a training subject: their resting head sits at its own COG, intercept
and eigenspace distances. For the first ``seconds`` of a session (``policy.neutral_seconds``
of the bundle) the runtime collects the per-frame features of every frame where the face
was found, and takes their per-feature median as the neutral vector that
``core.decision.decide(..., neutral=...)`` judges motion against. Until it has enough,
the loop commands stop (reason ``"calibrating"``). A recentre request clears it and starts
again; the user holds their head still, looking ahead, for those seconds.

"Seconds" are seconds of *source time* (each frame's time stamp), not a frame count: a
120 fps camera learns over the same 2 s as a 5 fps one. Each frame with a face counts the
time since the previous frame (the first one a frame period of the source), at most
``max_step_s``: frames without a face, and a stalled source, count nothing; at least
``min_samples`` frames are taken, whatever the rate.
"""

from __future__ import annotations

import math
import warnings

import numpy as np


class NeutralPose:
    """Collects good frames over ``seconds`` of source time, then holds their per-feature median."""

    def __init__(
        self, seconds: float, rate: float, *, max_step_s: float = 0.25, min_samples: int = 3
    ) -> None:
        if not math.isfinite(seconds) or seconds < 0:
            raise ValueError(f"neutral seconds {seconds} must be a finite number >= 0")
        if not math.isfinite(rate) or rate <= 0:
            raise ValueError(f"nominal frame rate {rate} must be a finite number > 0")
        self.seconds = float(seconds)
        self.period = 1.0 / float(rate)
        self.max_step_s = max(max_step_s, self.period)
        self.min_samples = min_samples
        self._samples: list[np.ndarray] = []
        self._covered = 0.0
        self._last_t: float | None = None
        self.value: np.ndarray | None = None
        self.spread: np.ndarray | None = None
        self.sessions = 0

    @property
    def enabled(self) -> bool:
        return self.seconds > 0

    @property
    def ready(self) -> bool:
        """True when no neutral is wanted or it has been learned."""
        return not self.enabled or self.value is not None

    @property
    def progress(self) -> tuple[float, float]:
        """(seconds of good frames collected, seconds needed)."""
        return self._covered, self.seconds

    def recentre(self) -> None:
        """Forget the neutral pose and learn it again from the next frames."""
        self._samples.clear()
        self._covered = 0.0
        self._last_t = None
        self.value = None
        self.spread = None

    def update(self, features: np.ndarray | None, t: float) -> bool:
        """Add one frame at source time ``t`` (None = no face: not counted); True when the neutral is ready."""
        if self.ready:
            return True
        step = (
            self.period
            if self._last_t is None
            else min(max(0.0, t - self._last_t), self.max_step_s)
        )
        self._last_t = t
        if features is None:
            return False
        self._samples.append(np.asarray(features, dtype=np.float64))
        self._covered += step
        if self._covered >= self.seconds - 1e-9 and len(self._samples) >= self.min_samples:
            stack = np.stack(self._samples)
            with warnings.catch_warnings():  # a feature the bundle lacks is NaN in every frame
                warnings.simplefilter("ignore", RuntimeWarning)
                self.value = np.nanmedian(stack, axis=0)
                self.spread = np.nanmedian(np.abs(stack - self.value), axis=0)
            self._samples.clear()
            self.sessions += 1
        return self.ready
