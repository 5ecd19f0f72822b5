"""A small CNN that regresses the head's (yaw_deg, pitch_deg) from the normalised face crop (beyond
the thesis).

``PoseNet(**params).fit(crops, angles)`` trains in torch on CPU (seeded; ``num_threads``
threads); ``predict(crops)`` gives (n, 2) degrees; ``weights_`` is the numpy
:class:`wheelintent.core.pose.PoseNetWeights` (batch norm folded into the convolutions, the
output scale into the last layer) that ``core.pose.pose_forward`` and the ONNX graph
``export.graphs.pose_net_graph`` compute exactly. No pickles: the weights are plain arrays.

Augmentation (each epoch, each crop): a random similarity warp of the crop (shift, scale,
rotation: the tracker's jitter of the face box), gamma and contrast of the grey levels,
Gaussian blur and noise, then the crop is normalised again to zero mean / unit variance (as
``core.face.cut_crop`` normalises). A small shift to the side and a yaw are not the same
thing: the shift is kept small (``max_shift`` of the crop) so the net learns where the
features lie inside the box, not the box itself.
"""

from __future__ import annotations

import math
import sys
from typing import Any

import numpy as np

from wheelintent.core.pose import PoseNetWeights, pose_forward
from wheelintent.training.methods import constructor_params


def augment_batch(
    x,
    gen,
    max_shift: float = 0.05,
    max_scale: float = 0.08,
    max_rot_deg: float = 5.0,
    noise: float = 0.15,
    blur_prob: float = 0.3,
):  # noqa: ANN001, ANN201 - torch tensors
    """Augmented copies of a batch of normalised crops (n, 1, S, S) (torch): similarity warp,
    gamma/contrast,
    blur, noise, renormalised to zero mean / unit variance per crop."""
    import torch
    import torch.nn.functional as F

    n, _, s, _ = x.shape

    def u(lo: float, hi: float, size: tuple[int, ...] = (n,)):  # noqa: ANN202
        return lo + (hi - lo) * torch.rand(size, generator=gen)

    ang = u(-max_rot_deg, max_rot_deg) * (math.pi / 180.0)
    sc = 1.0 / (1.0 + u(-max_scale, max_scale))
    theta = torch.zeros(n, 2, 3)
    theta[:, 0, 0] = sc * torch.cos(ang)
    theta[:, 0, 1] = -sc * torch.sin(ang)
    theta[:, 1, 0] = sc * torch.sin(ang)
    theta[:, 1, 1] = sc * torch.cos(ang)
    theta[:, :, 2] = u(-2 * max_shift, 2 * max_shift, (n, 2))  # grid units: the crop spans [-1, 1]
    grid = F.affine_grid(theta, list(x.shape), align_corners=False)
    y = F.grid_sample(x, grid, mode="bilinear", padding_mode="reflection", align_corners=False)
    lo = y.amin(dim=(1, 2, 3), keepdim=True)
    hi = y.amax(dim=(1, 2, 3), keepdim=True)
    y = ((y - lo) / (hi - lo).clamp_min(1e-6)) ** torch.exp(u(-0.4, 0.4)).view(n, 1, 1, 1)
    y = y * u(0.7, 1.3).view(n, 1, 1, 1)
    if blur_prob > 0 and float(torch.rand(1, generator=gen)) < blur_prob:
        sigma = float(u(0.5, 1.2, (1,)))
        r = torch.arange(-2, 3, dtype=torch.float32)
        k = torch.exp(-0.5 * (r / sigma) ** 2)
        k = k / k.sum()
        y = F.conv2d(F.pad(y, (2, 2, 0, 0), mode="reflect"), k.view(1, 1, 1, 5))
        y = F.conv2d(F.pad(y, (0, 0, 2, 2), mode="reflect"), k.view(1, 1, 5, 1))
    y = (y - y.mean(dim=(1, 2, 3), keepdim=True)) / y.std(dim=(1, 2, 3), keepdim=True).clamp_min(
        1e-6
    )
    return y + torch.randn(y.shape, generator=gen) * (noise * torch.rand(n, generator=gen)).view(
        n, 1, 1, 1
    )


class PoseNet:
    """Sklearn-style head-pose regressor: crops (n, S, S) float32 -> angles (n, 2) degrees (yaw,
    pitch)."""

    def __init__(
        self,
        channels: tuple[int, ...] = (8, 16, 32, 32),
        hidden: int = 32,
        input_pool: int = 2,
        epochs: int = 20,
        batch_size: int = 64,
        lr: float = 3e-3,
        weight_decay: float = 1e-4,
        angle_scale: float = 20.0,
        augment: bool = True,
        max_shift: float = 0.05,
        max_scale: float = 0.08,
        max_rot_deg: float = 5.0,
        noise: float = 0.15,
        seed: int = 0,
        num_threads: int = 1,
        progress: bool = False,
    ) -> None:
        self.channels = tuple(channels)
        self.hidden = hidden
        self.input_pool = input_pool
        self.epochs = epochs
        self.batch_size = batch_size
        self.lr = lr
        self.weight_decay = weight_decay
        self.angle_scale = angle_scale
        self.augment = augment
        self.max_shift = max_shift
        self.max_scale = max_scale
        self.max_rot_deg = max_rot_deg
        self.noise = noise
        self.seed = seed
        self.num_threads = num_threads
        self.progress = progress

    def get_params(self) -> dict[str, Any]:
        """The constructor parameters (sklearn style)."""
        return constructor_params(self)

    def _module(self, crop_size: int):  # noqa: ANN202 - torch type, imported lazily
        import torch
        from torch import nn

        torch.manual_seed(
            self.seed
        )  # before the layers: their initial weights are drawn as they are built
        layers: list[nn.Module] = [nn.AvgPool2d(self.input_pool)] if self.input_pool > 1 else []
        c = 1
        side = crop_size // self.input_pool
        for o in self.channels:
            layers += [
                nn.Conv2d(c, o, 3, padding=1, bias=False),
                nn.BatchNorm2d(o),
                nn.ReLU(),
                nn.MaxPool2d(2),
            ]
            c = o
            side //= 2
        if side < 1:
            raise ValueError(
                f"PoseNet: {len(self.channels)} pooling blocks after a "
                f"{self.input_pool}x pool need larger crops than {crop_size} px"
            )
        layers += [
            nn.Flatten(),
            nn.Linear(c * side * side, self.hidden),
            nn.ReLU(),
            nn.Linear(self.hidden, 2),
        ]
        return nn.Sequential(*layers)

    def fit(self, crops: np.ndarray, angles: np.ndarray) -> PoseNet:
        """Train on normalised crops (n, S, S) and their (yaw_deg, pitch_deg) (n, 2)."""
        import torch

        x = np.asarray(crops, np.float32)
        y = np.asarray(angles, np.float32)
        if x.ndim != 3 or x.shape[1] != x.shape[2]:
            raise ValueError(f"PoseNet.fit: crops must be (n, S, S), got {x.shape}")
        if y.shape != (len(x), 2) or not np.all(np.isfinite(y)):
            raise ValueError(
                f"PoseNet.fit: angles must be finite (n, 2) = ({len(x)}, 2), got {y.shape}"
            )
        if len(x) < 8:
            raise ValueError(f"PoseNet.fit: {len(x)} crops are too few to train on")
        threads = torch.get_num_threads()
        torch.set_num_threads(max(1, int(self.num_threads)))
        try:
            net = self._module(x.shape[1])
            gen = torch.Generator().manual_seed(self.seed)
            opt = torch.optim.AdamW(net.parameters(), lr=self.lr, weight_decay=self.weight_decay)
            steps = self.epochs * int(np.ceil(len(x) / self.batch_size))
            sched = torch.optim.lr_scheduler.OneCycleLR(
                opt, max_lr=self.lr, total_steps=max(steps, 1)
            )
            target = torch.from_numpy(y / self.angle_scale)
            epochs = range(self.epochs)
            if self.progress:
                try:
                    from tqdm import tqdm

                    epochs = tqdm(epochs, desc="pose net", file=sys.stderr, leave=False)
                except ImportError:  # pragma: no cover
                    pass
            self.loss_curve_: list[float] = []
            net.train()
            xt = torch.from_numpy(x[:, None])
            for _ in epochs:
                perm = torch.randperm(len(x), generator=gen)
                total = 0.0
                for i in range(0, len(x), self.batch_size):
                    idx = perm[i : i + self.batch_size]
                    if len(idx) < 2:
                        continue
                    xb = xt[idx]
                    if self.augment:
                        xb = augment_batch(
                            xb, gen, self.max_shift, self.max_scale, self.max_rot_deg, self.noise
                        )
                    loss = torch.nn.functional.smooth_l1_loss(net(xb), target[idx], beta=0.25)
                    opt.zero_grad()
                    loss.backward()
                    opt.step()
                    sched.step()
                    total += float(loss.detach()) * len(idx)
                self.loss_curve_.append(total / len(x))
            net.eval()
            self.weights_ = self._fold(net, x.shape[1])
        finally:
            torch.set_num_threads(threads)
        self.crop_size_ = int(x.shape[1])
        self.n_train_ = int(len(x))
        return self

    def _fold(self, net, crop_size: int) -> PoseNetWeights:  # noqa: ANN001
        """Numpy weights with each batch norm folded into its convolution and the angle scale into
        the last layer."""
        from torch import nn

        mods = list(net)
        convs, fcs = [], []
        for i, m in enumerate(mods):
            if isinstance(m, nn.Conv2d):
                bn = mods[i + 1]
                g = (
                    (bn.weight / (bn.running_var + bn.eps).sqrt())
                    .detach()
                    .numpy()
                    .astype(np.float64)
                )
                w = m.weight.detach().numpy().astype(np.float64) * g[:, None, None, None]
                b = bn.bias.detach().numpy() - bn.running_mean.detach().numpy() * g
                convs.append((w.astype(np.float32), b.astype(np.float32)))
            elif isinstance(m, nn.Linear):
                fcs.append(
                    (
                        m.weight.detach().numpy().astype(np.float32).copy(),
                        m.bias.detach().numpy().astype(np.float32).copy(),
                    )
                )
        w, b = fcs[-1]
        fcs[-1] = (
            (w * self.angle_scale).astype(np.float32),
            (b * self.angle_scale).astype(np.float32),
        )
        return PoseNetWeights(crop_size, tuple(convs), tuple(fcs), int(self.input_pool))

    def predict(self, crops: np.ndarray) -> np.ndarray:
        """(n, 2) (yaw_deg, pitch_deg) of normalised crops (n, S, S), by the folded numpy
        weights."""
        if not hasattr(self, "weights_"):
            raise RuntimeError("PoseNet is not fitted: call fit() first")
        x = np.asarray(crops, np.float32)
        if x.ndim == 2:
            x = x[None]
        return (
            np.stack([pose_forward(c, self.weights_) for c in x])
            if len(x)
            else np.zeros((0, 2), np.float32)
        )

    def predict_torch(self, crops: np.ndarray) -> np.ndarray:
        """The same through torch (batched, faster for many crops); equal to :meth:`predict` up to
        rounding."""
        import torch
        import torch.nn.functional as F

        wts = self.weights_
        x = torch.from_numpy(np.asarray(crops, np.float32)[:, None])
        with torch.no_grad():
            if wts.input_pool > 1:
                x = F.avg_pool2d(x, wts.input_pool)
            for w, b in wts.convs:
                x = F.max_pool2d(
                    F.relu(F.conv2d(x, torch.from_numpy(w), torch.from_numpy(b), padding=1)), 2
                )
            x = x.flatten(1)
            for i, (w, b) in enumerate(wts.fcs):
                x = F.linear(x, torch.from_numpy(w), torch.from_numpy(b))
                if i < len(wts.fcs) - 1:
                    x = F.relu(x)
        return x.numpy().astype(np.float32)
