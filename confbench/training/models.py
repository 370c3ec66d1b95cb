"""PyTorch definitions of the CNN confidence baselines CCNN, LGC-Net and OTB.

All models take the disparity in **pixels** (float32, N x 1 x H x W, invalid
pixels filled with 0) and apply their own input normalisation *inside*
``forward`` so the exported ONNX graphs take raw pixels too:

* :class:`CCNN` (Poggi & Mattoccia, BMVC 2016): ``disparity * scale`` with
  ``scale = 1/255`` (the reference training loader divides by 255; the official
  checkpoint instead expects raw values, see ``convert_ccnn_tf.py``).
  Fully convolutional, *valid* convolutions: output is (H-8) x (W-8); callers
  zero-pad by 4 (radius of the 9x9 patch) to keep the input size.
* :class:`ConfNet` (global net of LGC, Tosi et al. ECCV 2018): disparity in raw
  pixels, RGB 0-255 (no normalisation, as the reference). H, W multiples of 16.
* :class:`LGC`: local CCNN + ConfNet + late fusion; input H, W multiples of 16;
  output has the input's size (zero-padding by 4 inside for the valid towers).
* :class:`OTB` (Poggi et al. ECCV 2020): disparity in raw pixels. H, W
  multiples of 16.

Every model returns the **confidence in [0, 1]** (sigmoid applied) unless
``logits=True`` is passed to ``forward``.
"""
from __future__ import annotations

import torch
import torch.nn as nn
import torch.nn.functional as F


class CCNN(nn.Module):
    """CCNN: four 3x3 conv-64 (valid) + ReLU, two 1x1 conv-100 + ReLU, 1x1 -> logit."""

    radius = 4

    def __init__(self, scale: float = 1.0 / 255.0, in_channels: int = 1):
        super().__init__()
        self.scale = float(scale)
        ch = [in_channels, 64, 64, 64, 64]
        self.convs = nn.ModuleList(nn.Conv2d(ch[i], ch[i + 1], 3) for i in range(4))
        self.fc1 = nn.Conv2d(64, 100, 1)
        self.fc2 = nn.Conv2d(100, 100, 1)
        self.pred = nn.Conv2d(100, 1, 1)

    def forward(self, disp: torch.Tensor, logits: bool = False) -> torch.Tensor:
        x = disp * self.scale
        for c in self.convs:
            x = F.relu(c(x))
        x = F.relu(self.fc1(x))
        x = F.relu(self.fc2(x))
        x = self.pred(x)
        return x if logits else torch.sigmoid(x)


class _Enc(nn.Module):
    """conv3x3 (same) -> ReLU -> 2x2 max-pool; the skip is the pre-ReLU conv output
    (as the reference ``encoding_unit``)."""

    def __init__(self, cin, cout):
        super().__init__()
        self.conv = nn.Conv2d(cin, cout, 3, padding=1)

    def forward(self, x):
        c = self.conv(x)
        return F.max_pool2d(F.relu(c), 2), c


def _unet_layers(net, c: int, dec) -> None:
    """The U-Net layers ConfNet and OTB share, on input features of ``c`` channels: encoders
    e1 (c -> c), e2 (128), e3 (256), e4 (512); decoders of class ``dec`` d4 (256), d3 (128), d2 (64),
    d1 (32, skip = the input features); ``pred`` 3x3 conv -> 1 logit."""
    net.e1, net.e2, net.e3, net.e4 = _Enc(c, c), _Enc(c, 128), _Enc(128, 256), _Enc(256, 512)
    net.d4, net.d3, net.d2 = dec(512, 512, 256), dec(256, 256, 128), dec(128, 128, 64)
    net.d1 = dec(64, c, 32)
    net.pred = nn.Conv2d(32, 1, 3, padding=1)


def _unet(net, x, logits: bool):
    """The U-Net body ConfNet and OTB share: encoders e1-e4, decoders d4-d1 with the encoders'
    skips (d1's skip is the network's input features ``x``), then ``pred``; sigmoid unless ``logits``."""
    n1, _ = net.e1(x)
    n2, s2 = net.e2(n1)
    n3, s3 = net.e3(n2)
    n4, s4 = net.e4(n3)
    y = net.d1(net.d2(net.d3(net.d4(n4, s4), s3), s2), x)
    y = net.pred(y)
    return y if logits else torch.sigmoid(y)


class _DecTransposed(nn.Module):
    """3x3 stride-2 transposed conv + ReLU, concat skip, conv3x3 + ReLU (ConfNet decoder)."""

    def __init__(self, cin, cskip, cout):
        super().__init__()
        self.up = nn.ConvTranspose2d(cin, cout, 3, stride=2, padding=1, output_padding=1)
        self.conv = nn.Conv2d(cout + cskip, cout, 3, padding=1)

    def forward(self, x, skip):
        u = F.relu(self.up(x))
        return F.relu(self.conv(torch.cat([u, skip], 1)))


class _DecNearest(nn.Module):
    """nearest x2 upsampling, conv3x3 + ReLU, concat skip, conv3x3 + ReLU (OTB decoder)."""

    def __init__(self, cin, cskip, cout):
        super().__init__()
        self.up = nn.Conv2d(cin, cout, 3, padding=1)
        self.conv = nn.Conv2d(cout + cskip, cout, 3, padding=1)

    def forward(self, x, skip):
        u = F.relu(self.up(F.interpolate(x, scale_factor=2.0, mode="nearest")))
        return F.relu(self.conv(torch.cat([u, skip], 1)))


class ConfNet(nn.Module):
    """LGC's global network: U-Net on RGB (0-255) + disparity (px); H, W multiples of 16."""

    multiple = 16

    def __init__(self):
        super().__init__()
        self.rgb = nn.Conv2d(3, 32, 3, padding=1)
        self.disp = nn.Conv2d(1, 32, 3, padding=1)
        _unet_layers(self, 64, _DecTransposed)

    def forward(self, disp, rgb, logits: bool = False):
        x = torch.cat([F.relu(self.rgb(rgb)), F.relu(self.disp(disp))], 1)
        return _unet(self, x, logits)  # the reference forwards the concatenated input to d1, not s1


class _Tower(nn.Module):
    """four 3x3 conv-64, valid, ReLU (9x9 receptive field)."""

    def __init__(self):
        super().__init__()
        ch = [1, 64, 64, 64, 64]
        self.convs = nn.ModuleList(nn.Conv2d(ch[i], ch[i + 1], 3) for i in range(4))

    def forward(self, x):
        for c in self.convs:
            x = F.relu(c(x))
        return x


class LGCFusion(nn.Module):
    """Late fusion: towers on disparity (px), local conf x255, global conf x255 -> 192 ->
    1x1-100 -> 1x1-100 -> 1 logit. Valid convolutions (output = input - 8)."""

    def __init__(self):
        super().__init__()
        self.t_disp, self.t_local, self.t_global = _Tower(), _Tower(), _Tower()
        self.fc1 = nn.Conv2d(192, 100, 1)
        self.fc2 = nn.Conv2d(100, 100, 1)
        self.pred = nn.Conv2d(100, 1, 1)

    def forward(self, disp, local, glob, logits: bool = False):
        x = torch.cat([self.t_global(glob * 255.0), self.t_local(local * 255.0), self.t_disp(disp)], 1)
        x = F.relu(self.fc1(x))
        x = F.relu(self.fc2(x))
        x = self.pred(x)
        return x if logits else torch.sigmoid(x)


class LGC(nn.Module):
    """LGC-Net = local CCNN + global ConfNet + late fusion; output has the input's size.

    Inputs: disparity (N,1,H,W) px, RGB (N,3,H,W) 0-255; H, W multiples of 16
    (the runtime zero-pads bottom/right). Zero padding by 4 around the disparity
    for CCNN and around the three fusion inputs for the valid towers.
    """

    multiple = 16

    def __init__(self, local: CCNN = None, glob: ConfNet = None, fusion: LGCFusion = None):
        super().__init__()
        self.local = local or CCNN()
        self.glob = glob or ConfNet()
        self.fusion = fusion or LGCFusion()

    def forward(self, disp, rgb, logits: bool = False):
        loc = self.local(F.pad(disp, (4, 4, 4, 4)))
        glo = self.glob(disp, rgb)
        p = lambda t: F.pad(t, (4, 4, 4, 4))
        return self.fusion(p(disp), p(loc), p(glo), logits=logits)


class OTB(nn.Module):
    """OTB: U-Net on the disparity alone (raw px); conv3x3-32, encoders 32/128/256/512
    (conv + ReLU + max-pool), decoders nearest x2 + conv with skips 256/128/64/32, 3x3 -> logit."""

    multiple = 16

    def __init__(self):
        super().__init__()
        self.stem = nn.Conv2d(1, 32, 3, padding=1)
        _unet_layers(self, 32, _DecNearest)

    def forward(self, disp, logits: bool = False):
        s0 = F.relu(self.stem(disp))
        return _unet(self, s0, logits)  # the reference forwards the stem output to d1, not s1


def build(name: str) -> nn.Module:
    """A fresh model by name: ``ccnn``, ``confnet``, ``lgc`` or ``otb``."""
    return {"ccnn": CCNN, "confnet": ConfNet, "lgc": LGC, "otb": OTB}[name]()
