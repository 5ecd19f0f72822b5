"""The learned head-pose estimator's forward pass: numpy reference (beyond the thesis).

A small CNN on the normalised grey crop of ``core.face.observe_head`` regresses the head's
(yaw_deg, pitch_deg): an ``input_pool`` x ``input_pool`` average pool (stride = size; 2 halves
a 64 px crop to 32 px), ``len(convs)`` blocks of [3x3 convolution, padding 1 -> ReLU -> 2x2
max pool, stride 2], flattened (channel-major, as torch and ONNX flatten), then fully
connected layers with ReLU between them; the last layer's two outputs are degrees (the
training's output scale is folded into it, and batch normalisation into the convolutions).

Everything is plain float32 arrays (``PoseNetWeights``), JSON/.npy-able, trained by
``training.pose_net`` and exported 1:1 as the ONNX graph ``export.graphs.pose_net_graph``.
Angles follow the dataset convention: yaw > 0 = turned to the subject's own right,
pitch > 0 = facing up.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: the estimator's outputs, in order
POSE_OUTPUTS: tuple[str, ...] = ("yaw", "pitch")


@dataclass(frozen=True)
class PoseNetWeights:
    """Conv (weight (O, C, 3, 3), bias (O,)) and fully connected (weight (O, I), bias (O,)) layers."""

    crop_size: int
    convs: tuple[tuple[np.ndarray, np.ndarray], ...]
    fcs: tuple[tuple[np.ndarray, np.ndarray], ...]
    input_pool: int = 1

    def __post_init__(self) -> None:
        if not self.convs or not self.fcs:
            raise ValueError(
                "PoseNetWeights needs at least one convolution and one fully connected layer"
            )
        c = 1
        for i, (w, b) in enumerate(self.convs):
            if w.ndim != 4 or w.shape[1] != c or w.shape[2:] != (3, 3) or b.shape != (w.shape[0],):
                raise ValueError(
                    f"PoseNetWeights: conv {i} has weight {w.shape} / bias {b.shape}, expected (O, {c}, 3, 3) / (O,)"
                )
            c = w.shape[0]
        if self.input_pool < 1 or self.crop_size // self.input_pool < 2 ** len(self.convs):
            raise ValueError(
                f"PoseNetWeights: crop {self.crop_size} / input_pool {self.input_pool} is too small "
                f"for {len(self.convs)} pooling blocks"
            )
        side = self.crop_size // self.input_pool
        for _ in self.convs:
            side //= 2
        n = c * side * side
        for i, (w, b) in enumerate(self.fcs):
            if w.ndim != 2 or w.shape[1] != n or b.shape != (w.shape[0],):
                raise ValueError(
                    f"PoseNetWeights: fc {i} has weight {w.shape} / bias {b.shape}, expected (O, {n}) / (O,)"
                )
            n = w.shape[0]
        if n != len(POSE_OUTPUTS):
            raise ValueError(
                f"PoseNetWeights: the last layer has {n} outputs, expected {len(POSE_OUTPUTS)} (yaw, pitch)"
            )

    def arrays(self) -> dict[str, np.ndarray]:
        """Name -> float32 array (conv0_w, conv0_b, ..., fc0_w, fc0_b, ...) for .npy files."""
        out: dict[str, np.ndarray] = {}
        for kind, layers in (("conv", self.convs), ("fc", self.fcs)):
            for i, (w, b) in enumerate(layers):
                out[f"{kind}{i}_w"] = np.ascontiguousarray(w, np.float32)
                out[f"{kind}{i}_b"] = np.ascontiguousarray(b, np.float32)
        return out

    @classmethod
    def from_arrays(
        cls, crop_size: int, arrays: dict[str, np.ndarray], input_pool: int = 1
    ) -> PoseNetWeights:
        """Inverse of :meth:`arrays`."""

        def layers(kind: str) -> tuple[tuple[np.ndarray, np.ndarray], ...]:
            out = []
            i = 0
            while f"{kind}{i}_w" in arrays:
                out.append(
                    (
                        np.asarray(arrays[f"{kind}{i}_w"], np.float32),
                        np.asarray(arrays[f"{kind}{i}_b"], np.float32),
                    )
                )
                i += 1
            return tuple(out)

        return cls(int(crop_size), layers("conv"), layers("fc"), int(input_pool))

    @property
    def n_params(self) -> int:
        return int(sum(a.size for a in self.arrays().values()))


def conv3x3_relu_pool(x: np.ndarray, w: np.ndarray, b: np.ndarray) -> np.ndarray:
    """One block: 3x3 convolution (padding 1, cross-correlation as torch/ONNX), ReLU, 2x2 max pool (floor)."""
    c, h, wd = x.shape
    xp = np.pad(x, ((0, 0), (1, 1), (1, 1)))
    win = np.lib.stride_tricks.sliding_window_view(xp, (3, 3), axis=(1, 2))  # (C, H, W, 3, 3)
    cols = win.transpose(1, 2, 0, 3, 4).reshape(h * wd, c * 9)
    y = cols @ w.reshape(w.shape[0], -1).T + b  # (H*W, O)
    y = np.maximum(y, 0.0).T.reshape(w.shape[0], h, wd)
    h2, w2 = h // 2, wd // 2
    return (
        y[:, : 2 * h2, : 2 * w2]
        .reshape(w.shape[0], h2, 2, w2, 2)
        .max(axis=(2, 4))
        .astype(np.float32)
    )


def pose_forward(crop: np.ndarray, weights: PoseNetWeights) -> np.ndarray:
    """(yaw_deg, pitch_deg) of one normalised crop by the pose CNN (numpy reference of the ONNX graph)."""
    x = np.asarray(crop, dtype=np.float32)
    if x.shape != (weights.crop_size, weights.crop_size):
        raise ValueError(
            f"pose_forward: crop is {x.shape}, the pose net expects {weights.crop_size}x{weights.crop_size}"
        )
    p = weights.input_pool
    if p > 1:
        h = x.shape[0] // p
        x = x[: h * p, : h * p].reshape(h, p, h, p).mean(axis=(1, 3), dtype=np.float32)
    x = x[None]
    for w, b in weights.convs:
        x = conv3x3_relu_pool(x, w, b)
    v = x.reshape(-1)
    for i, (w, b) in enumerate(weights.fcs):
        v = w @ v + b
        if i < len(weights.fcs) - 1:
            v = np.maximum(v, 0.0)
    return v.astype(np.float32)
