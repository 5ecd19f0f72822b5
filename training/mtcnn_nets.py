"""MTCNN's three nets (Zhang et al. 2016) as torch modules, for loading facenet-pytorch's weights.

The layer names and shapes match the state dicts ``data/pnet.pt``, ``rnet.pt``, ``onet.pt`` of
the ``facenet-pytorch`` wheel (MIT), so ``load_state_dict(strict=True)`` checks that every
tensor is there. The nets are rebuilt here (not imported from that wheel, which pins an old
torch and numpy); only their weights are read, with ``torch.load(weights_only=True)``.

Inputs are RGB, NCHW, float32, ``(pixel - 127.5) / 128``. Outputs, in this order (the ONNX
graphs keep these names):

- P-Net (any H, W >= 12): ``reg`` (N, 4, h, w) box offsets, ``prob`` (N, 2, h, w) softmax
  (channel 1 = face); one cell per 12x12 window at stride 2.
- R-Net (24x24): ``reg`` (N, 4), ``prob`` (N, 2).
- O-Net (48x48): ``reg`` (N, 4), ``landmarks`` (N, 10) = x1..x5, y1..y5 as fractions of
  the box (left eye, right eye, nose, left and right mouth corner, image left first),
  ``prob`` (N, 2).

The fully connected layers flatten (N, C, H, W) as (N, W, H, C), as the original Caffe/TF
weights expect (facenet-pytorch's ``permute(0, 3, 2, 1)``).
"""

from __future__ import annotations

from pathlib import Path

import torch
from torch import nn

#: net name -> input side (None = fully convolutional, any size)
NET_INPUT_SIZE: dict[str, int | None] = {"pnet": None, "rnet": 24, "onet": 48}
#: net name -> output names, in the order the modules return them
NET_OUTPUTS: dict[str, tuple[str, ...]] = {
    "pnet": ("reg", "prob"),
    "rnet": ("reg", "prob"),
    "onet": ("reg", "landmarks", "prob"),
}


class PNet(nn.Module):
    """The proposal net: fully convolutional, 12x12 receptive field, stride 2."""

    def __init__(self) -> None:
        super().__init__()
        self.conv1 = nn.Conv2d(3, 10, kernel_size=3)
        self.prelu1 = nn.PReLU(10)
        self.pool1 = nn.MaxPool2d(2, 2, ceil_mode=True)
        self.conv2 = nn.Conv2d(10, 16, kernel_size=3)
        self.prelu2 = nn.PReLU(16)
        self.conv3 = nn.Conv2d(16, 32, kernel_size=3)
        self.prelu3 = nn.PReLU(32)
        self.conv4_1 = nn.Conv2d(32, 2, kernel_size=1)
        self.conv4_2 = nn.Conv2d(32, 4, kernel_size=1)

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        x = self.prelu1(self.conv1(x))
        x = self.pool1(x)
        x = self.prelu2(self.conv2(x))
        x = self.prelu3(self.conv3(x))
        return self.conv4_2(x), torch.softmax(self.conv4_1(x), dim=1)


class RNet(nn.Module):
    """The refine net on 24x24 candidates."""

    def __init__(self) -> None:
        super().__init__()
        self.conv1 = nn.Conv2d(3, 28, kernel_size=3)
        self.prelu1 = nn.PReLU(28)
        self.pool1 = nn.MaxPool2d(3, 2, ceil_mode=True)
        self.conv2 = nn.Conv2d(28, 48, kernel_size=3)
        self.prelu2 = nn.PReLU(48)
        self.pool2 = nn.MaxPool2d(3, 2, ceil_mode=True)
        self.conv3 = nn.Conv2d(48, 64, kernel_size=2)
        self.prelu3 = nn.PReLU(64)
        self.dense4 = nn.Linear(576, 128)
        self.prelu4 = nn.PReLU(128)
        self.dense5_1 = nn.Linear(128, 2)
        self.dense5_2 = nn.Linear(128, 4)

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        x = self.pool1(self.prelu1(self.conv1(x)))
        x = self.pool2(self.prelu2(self.conv2(x)))
        x = self.prelu3(self.conv3(x))
        x = x.permute(0, 3, 2, 1).reshape(x.shape[0], -1)
        x = self.prelu4(self.dense4(x))
        return self.dense5_2(x), torch.softmax(self.dense5_1(x), dim=1)


class ONet(nn.Module):
    """The output net on 48x48 candidates: box offsets, 5 landmarks, face probability."""

    def __init__(self) -> None:
        super().__init__()
        self.conv1 = nn.Conv2d(3, 32, kernel_size=3)
        self.prelu1 = nn.PReLU(32)
        self.pool1 = nn.MaxPool2d(3, 2, ceil_mode=True)
        self.conv2 = nn.Conv2d(32, 64, kernel_size=3)
        self.prelu2 = nn.PReLU(64)
        self.pool2 = nn.MaxPool2d(3, 2, ceil_mode=True)
        self.conv3 = nn.Conv2d(64, 64, kernel_size=3)
        self.prelu3 = nn.PReLU(64)
        self.pool3 = nn.MaxPool2d(2, 2, ceil_mode=True)
        self.conv4 = nn.Conv2d(64, 128, kernel_size=2)
        self.prelu4 = nn.PReLU(128)
        self.dense5 = nn.Linear(1152, 256)
        self.prelu5 = nn.PReLU(256)
        self.dense6_1 = nn.Linear(256, 2)
        self.dense6_2 = nn.Linear(256, 4)
        self.dense6_3 = nn.Linear(256, 10)

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        x = self.pool1(self.prelu1(self.conv1(x)))
        x = self.pool2(self.prelu2(self.conv2(x)))
        x = self.pool3(self.prelu3(self.conv3(x)))
        x = self.prelu4(self.conv4(x))
        x = x.permute(0, 3, 2, 1).reshape(x.shape[0], -1)
        x = self.prelu5(self.dense5(x))
        return self.dense6_2(x), self.dense6_3(x), torch.softmax(self.dense6_1(x), dim=1)


NETS: dict[str, type[nn.Module]] = {"pnet": PNet, "rnet": RNet, "onet": ONet}


def load_net(name: str, state_dict_path: str | Path) -> nn.Module:
    """One net with its weights from a facenet-pytorch state dict file (strict: every tensor must
    match)."""
    if name not in NETS:
        raise ValueError(f"unknown MTCNN net {name!r}: one of {', '.join(NETS)}")
    state = torch.load(str(state_dict_path), map_location="cpu", weights_only=True)
    net = NETS[name]()
    net.load_state_dict(state, strict=True)
    return net.eval()


def export_onnx(net: nn.Module, name: str, out: str | Path, opset: int = 17) -> None:
    """Export one net to ONNX (P-Net with dynamic batch, H and W; R/O-Net with dynamic batch)."""
    side = NET_INPUT_SIZE[name]
    example = torch.zeros(
        2, 3, side or 48, side or 64
    )  # batch 2: a size-1 dim would be specialised
    batch = torch.export.Dim("batch", min=1, max=4096)
    if side is None:
        h = torch.export.Dim("height", min=12, max=8192)
        w = torch.export.Dim("width", min=12, max=8192)
        dims = {"x": {0: batch, 2: h, 3: w}}
    else:
        dims = {"x": {0: batch}}
    with torch.no_grad():
        prog = torch.onnx.export(
            net,
            (example,),
            dynamo=True,
            opset_version=opset,
            input_names=["image"],
            output_names=list(NET_OUTPUTS[name]),
            dynamic_shapes=dims,
            external_data=False,
        )
    prog.save(str(out))
