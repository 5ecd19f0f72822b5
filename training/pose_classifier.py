"""A learned 4-way head-pose classifier (centre / left / right / up) on small grey images (beyond
the thesis).

The thesis classifies pose from hand-made features (3.3.4, 3.4); this module is the learned
alternative for grey whole-scene images such as cmu-faces-dev (32x30, head and shoulders): a
small convolutional network in torch, trained on CPU with one thread, seeded, with augmentation
(shift / scale / rotation, gamma, noise, and a horizontal flip that swaps the left and right
labels), per-image normalisation (zero mean, unit variance, against lighting) and an ensemble of a
few seeds whose softmax outputs are averaged.

Every hyper-parameter is a field of :class:`CnnConfig`, fixed in advance (it is not tuned on the
subjects it is evaluated on). ``CnnPoseClassifier(cfg).fit(images, labels)`` then
``predict(images)`` / ``predict_proba(images)``. torch is imported inside the functions that
need it, so importing this module is cheap.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np

#: The four poses, in the column order of predict_proba.
POSES4: tuple[str, ...] = ("centre", "left", "right", "up")
#: Every image is area-resized to this (width, height): cmu-faces-dev's native quarter resolution.
INPUT_SIZE: tuple[int, int] = (32, 30)
#: The label a horizontal flip turns each pose into (the subject's own left becomes their right).
FLIP_LABEL: dict[str, str] = {"centre": "centre", "left": "right", "right": "left", "up": "up"}


class PoseClassifierError(ValueError):
    """Input the pose classifier cannot use: the message names the argument, the item and the
    problem."""


@dataclass(frozen=True)
class CnnConfig:
    """Hyper-parameters of the CNN pose classifier, all fixed in advance (none is chosen on test
    subjects)."""

    epochs: int = 40
    batch_size: int = 32
    lr: float = 3e-3
    weight_decay: float = 1e-3
    label_smoothing: float = 0.1
    dropout: float = 0.3
    channels: tuple[int, int, int] = (16, 32, 64)
    seeds: tuple[int, ...] = (0, 1, 2)
    max_shift_px: float = 2.0
    max_scale: float = 0.1
    max_rotation_deg: float = 10.0
    max_log_gamma: float = 0.4
    noise_std: float = 0.1
    flip: bool = True
    threads: int = 1

    def __post_init__(self) -> None:
        """Refuse values that cannot train."""
        if self.epochs < 1 or self.batch_size < 1 or not self.seeds:
            raise PoseClassifierError(
                f"CnnConfig: epochs, batch_size must be >= 1 and seeds non-empty, got {self}"
            )
        if self.lr <= 0 or self.threads < 1:
            raise PoseClassifierError(
                "CnnConfig: lr must be > 0 and threads >= "
                f"1, got lr={self.lr}, threads={self.threads}"
            )


def prepare_images(images: Sequence[np.ndarray], name: str = "images") -> np.ndarray:
    """Grey images -> float32 (N, 30, 32) in [0, 1], area-resized to INPUT_SIZE; refuses anything
    else by index."""
    if len(images) == 0:
        raise PoseClassifierError(f"{name}: empty, need at least one image")
    out = np.empty((len(images), INPUT_SIZE[1], INPUT_SIZE[0]), np.float32)
    for i, im in enumerate(images):
        a = np.asarray(im)
        if a.ndim == 3 and a.shape[2] == 3:
            a = cv2.cvtColor(a if a.dtype == np.uint8 else a.astype(np.float32), cv2.COLOR_BGR2GRAY)
        if a.ndim != 2 or min(a.shape) < 4:
            raise PoseClassifierError(
                f"{name}[{i}]: expected a grey HxW image (H, W >= 4), got shape {a.shape}"
            )
        if a.dtype == np.uint8:
            f = a.astype(np.float32) / 255.0
        elif np.issubdtype(a.dtype, np.floating):
            f = a.astype(np.float32)
            if not np.all(np.isfinite(f)):
                raise PoseClassifierError(f"{name}[{i}]: contains NaN or infinite pixels")
        else:
            raise PoseClassifierError(
                f"{name}[{i}]: pixel type {a.dtype} not supported (uint8 or float)"
            )
        if f.shape != (INPUT_SIZE[1], INPUT_SIZE[0]):
            f = cv2.resize(f, INPUT_SIZE, interpolation=cv2.INTER_AREA)
        out[i] = f
    return out


def standardise(x: np.ndarray) -> np.ndarray:
    """Per-image normalisation: each image to zero mean and unit variance (a flat image stays
    zero)."""
    axes = tuple(range(1, x.ndim))
    mu = x.mean(axis=axes, keepdims=True)
    sd = x.std(axis=axes, keepdims=True)
    return ((x - mu) / np.maximum(sd, 1e-6)).astype(np.float32)


def encode_labels(labels: Sequence[str], n: int) -> np.ndarray:
    """Pose names -> indices into POSES4, refusing unknown names and a count that does not match the
    images."""
    if len(labels) != n:
        raise PoseClassifierError(f"labels: {len(labels)} labels for {n} images")
    bad = sorted({str(lab) for lab in labels if lab not in POSES4})
    if bad:
        raise PoseClassifierError(f"labels: unknown pose(s) {bad}; expected one of {list(POSES4)}")
    y = np.array([POSES4.index(lab) for lab in labels], np.int64)
    if len(set(y.tolist())) < 2:
        raise PoseClassifierError(
            f"labels: need at least two different poses, got only {sorted(set(labels))}"
        )
    return y


def _network(cfg: CnnConfig) -> Any:
    """Three conv-BN-ReLU-maxpool stages (30x32 -> 3x4), dropout, one linear layer to the four
    poses."""
    import torch.nn as nn

    c1, c2, c3 = cfg.channels
    layers: list[Any] = []
    for cin, cout in ((1, c1), (c1, c2), (c2, c3)):
        layers += [
            nn.Conv2d(cin, cout, 3, padding=1, bias=False),
            nn.BatchNorm2d(cout),
            nn.ReLU(),
            nn.MaxPool2d(2),
        ]
    return nn.Sequential(
        *layers, nn.Flatten(), nn.Dropout(cfg.dropout), nn.Linear(c3 * 3 * 4, len(POSES4))
    )


def _augment(x: Any, y: Any, cfg: CnnConfig, gen: Any) -> tuple[Any, Any]:
    """Random flip (left/right labels swapped), affine shift/scale/rotation, gamma, then standardise
    and add noise."""
    import torch
    import torch.nn.functional as F

    n, _, h, w = x.shape
    if cfg.flip:
        flip = torch.rand(n, generator=gen) < 0.5
        x = torch.where(flip[:, None, None, None], x.flip(-1), x)
        swap = torch.tensor([POSES4.index(FLIP_LABEL[p]) for p in POSES4])
        y = torch.where(flip, swap[y], y)
    ang = (torch.rand(n, generator=gen) * 2 - 1) * np.deg2rad(cfg.max_rotation_deg)
    sc = 1 + (torch.rand(n, generator=gen) * 2 - 1) * cfg.max_scale
    tx = (torch.rand(n, generator=gen) * 2 - 1) * cfg.max_shift_px * 2 / w
    ty = (torch.rand(n, generator=gen) * 2 - 1) * cfg.max_shift_px * 2 / h
    cos, sin = torch.cos(ang) / sc, torch.sin(ang) / sc
    theta = torch.stack(
        [torch.stack([cos, -sin * h / w, tx], 1), torch.stack([sin * w / h, cos, ty], 1)], 1
    )
    grid = F.affine_grid(theta, list(x.shape), align_corners=False)
    x = F.grid_sample(x, grid, padding_mode="border", align_corners=False)
    gamma = torch.exp((torch.rand(n, 1, 1, 1, generator=gen) * 2 - 1) * cfg.max_log_gamma)
    x = x.clamp_min(0) ** gamma
    mu = x.mean(dim=(1, 2, 3), keepdim=True)
    sd = x.std(dim=(1, 2, 3), keepdim=True, correction=0).clamp_min(1e-6)  # as standardise()
    x = (x - mu) / sd + cfg.noise_std * torch.randn(x.shape, generator=gen)
    return x, y


def train_network(x: np.ndarray, y: np.ndarray, cfg: CnnConfig, seed: int) -> Any:
    """One seeded network trained with AdamW and a one-cycle learning rate on images in [0, 1] (N,
    H, W)."""
    import torch
    import torch.nn as nn

    torch.set_num_threads(cfg.threads)
    torch.manual_seed(seed)
    gen = torch.Generator().manual_seed(seed)
    net = _network(cfg)
    opt = torch.optim.AdamW(net.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    steps = cfg.epochs * int(np.ceil(len(x) / cfg.batch_size))
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, max_lr=cfg.lr, total_steps=steps)
    loss_fn = nn.CrossEntropyLoss(label_smoothing=cfg.label_smoothing)
    xt, yt = torch.from_numpy(x[:, None]), torch.from_numpy(y)
    net.train()
    for _ in range(cfg.epochs):
        order = torch.randperm(len(xt), generator=gen)
        for b in range(0, len(xt), cfg.batch_size):
            idx = order[b : b + cfg.batch_size]
            if len(idx) < 2:  # BatchNorm needs two images
                continue
            xb, yb = _augment(xt[idx], yt[idx], cfg, gen)
            opt.zero_grad()
            loss_fn(net(xb), yb).backward()
            opt.step()
            sched.step()
    return net.eval()


class CnnPoseClassifier:
    """An ensemble of small CNNs over the four poses; fit on labelled grey images, predict poses or
    probabilities."""

    def __init__(self, config: CnnConfig | None = None) -> None:
        self.config = config or CnnConfig()
        self.nets_: list[Any] = []
        self.fit_subjects_: tuple[str, ...] = ()

    def fit(
        self,
        images: Sequence[np.ndarray],
        labels: Sequence[str],
        subjects: Sequence[str] | None = None,
    ) -> CnnPoseClassifier:
        """Train one network per seed; ``subjects`` (optional) is recorded so callers can check who
        was trained on."""
        x = prepare_images(images)
        y = encode_labels(labels, len(x))
        if subjects is not None and len(subjects) != len(x):
            raise PoseClassifierError(f"subjects: {len(subjects)} subject ids for {len(x)} images")
        self.fit_subjects_ = tuple(sorted(set(subjects))) if subjects is not None else ()
        self.nets_ = [train_network(x, y, self.config, s) for s in self.config.seeds]
        return self

    def predict_proba(self, images: Sequence[np.ndarray]) -> np.ndarray:
        """(N, 4) mean softmax of the ensemble, columns in POSES4 order."""
        import torch

        if not self.nets_:
            raise PoseClassifierError("CnnPoseClassifier: predict before fit")
        torch.set_num_threads(self.config.threads)
        x = torch.from_numpy(standardise(prepare_images(images))[:, None])
        with torch.no_grad():
            p = torch.stack([torch.softmax(net(x), 1) for net in self.nets_]).mean(0)
        return p.numpy().astype(np.float64)

    def predict(
        self, images: Sequence[np.ndarray], min_confidence: float = 0.0
    ) -> list[str | None]:
        """The most probable pose of each image; None where its probability is below
        ``min_confidence``."""
        p = self.predict_proba(images)
        best = p.argmax(1)
        return [POSES4[b] if p[i, b] >= min_confidence else None for i, b in enumerate(best)]
