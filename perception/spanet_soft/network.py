"""SPANet-soft: a crop + environment + bite-size -> success rates of (skewer, scoop, twirl).

Base network: SPANet's trunk *geometry*, made small enough for a CPU.

SPANet (Feng et al. 2019; ``../shared/reference/spanet.md``) runs a Conv7 and a Conv3 at full
resolution, then conv + max-pool stages (channels 16 -> 32 -> 64 -> 128 -> 256) and three
passes of one shared 256-channel residual block, then a flatten -> 2048 -> 2048 head. It was
built for 144 x 144 crops. At SPANet-soft's 288 x 288 the same layers cost ~2.3 GMAC per crop,
far over the CPU budget (README, "SPANet-soft"), and the flatten (18 x 18 x 256 = 82,944
values) would feed a 170 M-parameter Linear.

This network keeps SPANet's channel progression and its 9 x 9 x 256 final map, and spends
its compute where it pays on a CPU. The stem is a 4x4 stride-4 Conv-BN-ReLU (3 -> 32 channels,
a "patchify" stem as in ConvNeXt): full-resolution convolutions on 3 input channels use a
CPU poorly (the comparison with a stride-2 stem is in the CHANGELOG). Three stride-2 3x3 Conv-BN-ReLU
stages follow (64, 128, 256 channels: 72 -> 36 -> 18 -> 9 px): ~80 MMAC per crop, 0.41 M
parameters. The shared residual block is left out (at 9 x 9 x 256 it costs as much as half the
rest of the forward pass) and the flatten head is replaced by global average pooling, which makes the feature
translation-invariant (an item's success does not depend on where in its box the food sits)
and keeps the parameter count fit for user-sized datasets (hundreds of trials, not
thousands). No pretrained weights: none may be downloaded, and the training data (crops of
one plate setup) is narrow enough for a small network trained from scratch. The crops go in
as they are, in [0, 1]: the stem has no padding, so the batch norm right after it absorbs
a fixed input offset and scale (no normalization pass over the crops needed).

Head. As in the paper, the two one-hot vectors are concatenated with the image feature
vector; a two-layer MLP with a sigmoid maps it to three success rates in [0, 1]. Two
changes make the side inputs learnable in few steps (they are the features the paper's
decisions turn on: wall vs isolated, bite-sized or not): the one-hots enter centred
(0/1 -> -1/+1, so both values of a flag move the hidden layer, not only the 1), and they also
pass through their own 4 -> 64 linear embedding added to the hidden layer. That embedding
adds nothing to what the network can represent (a Linear on the concatenation already
could); it gives the four side inputs a second parameter path, so each optimizer step
moves their effect further; the planted-rule test (wall -> scoop 0.85, isolated -> 0.2)
learns in a few epochs with both changes and not without them (figures in the CHANGELOG).

Forward time: ``python -m perception.bench_spanet`` (figure in the module README).
"""
from __future__ import annotations

import torch
from torch import nn

from .crop import validate_crops
from .encoding import ACTIONS, CROP_SIZE
from .errors import SpanetInputError

__all__ = ["ARCHITECTURE", "SpanetSoft"]

#: Architecture id stored in checkpoints; bump when the layer layout changes.
ARCHITECTURE = "spanet_soft/patch4-s2x3-gap-mlp/v1"
#: Channels of the stride-4 stem, then of each stride-2 stage (SPANet's progression from 32).
STEM_CHANNELS = 32
STAGE_CHANNELS: tuple[int, ...] = (64, 128, 256)
HIDDEN = 64


def _conv_bn_relu(c_in: int, c_out: int, kernel: int, stride: int, padding: int) -> nn.Sequential:
    return nn.Sequential(
        nn.Conv2d(c_in, c_out, kernel_size=kernel, stride=stride, padding=padding, bias=False),
        nn.BatchNorm2d(c_out),
        nn.ReLU(inplace=True),
    )


class SpanetSoft(nn.Module):
    """SPANet-soft success-rate network.

    ``model(crops, env, size)``:
        crops: (N, 3, 288, 288) float in [0, 1], RGB, channel-first (see :func:`crop_item`).
        env: (N, 2) one-hot (isolated, wall).
        size: (N, 2) one-hot (bite-sized, not bite-sized).
        returns: (N, 3) success rates in [0, 1] for :data:`ACTIONS` = (skewer, scoop, twirl).

    Inputs are validated (shape, dtype, finiteness, one-hot rows); a bad input raises
    :class:`SpanetInputError` saying which tensor is wrong and how. Call ``model.eval()``
    before predicting: in eval mode each row's output depends on that row alone.
    """

    def __init__(self) -> None:
        super().__init__()
        stages, c = [_conv_bn_relu(3, STEM_CHANNELS, 4, 4, 0)], STEM_CHANNELS
        for c_out in STAGE_CHANNELS:
            stages.append(_conv_bn_relu(c, c_out, 3, 2, 1))
            c = c_out
        self.trunk = nn.Sequential(*stages)
        self.pool = nn.AdaptiveAvgPool2d(1)
        self.hidden = nn.Linear(c + 2 + 2, HIDDEN)  # on concat(image feature, env, size)
        self.side_embed = nn.Linear(2 + 2, HIDDEN)  # second path for the side inputs (docstring)
        self.out = nn.Linear(HIDDEN, len(ACTIONS))
        self.feature_dim = c

    def features(self, crops: torch.Tensor) -> torch.Tensor:
        """(N, 3, 288, 288) crops -> (N, 256) image feature vectors (no validation)."""
        return self.pool(self.trunk(crops)).flatten(1)

    def forward(self, crops: torch.Tensor, env: torch.Tensor, size: torch.Tensor) -> torch.Tensor:
        _check_inputs(crops, env, size)
        feat = self.features(crops)
        side = torch.cat([env, size], dim=1).to(feat.dtype) * 2.0 - 1.0  # centred one-hots
        h = torch.relu(self.hidden(torch.cat([feat, side], dim=1)) + self.side_embed(side))
        return torch.sigmoid(self.out(h))


def _check_one_hot(name: str, v: torch.Tensor, n: int, labels: str) -> None:
    if not isinstance(v, torch.Tensor):
        raise SpanetInputError(f"{name} must be a torch.Tensor of shape ({n}, 2), got {type(v).__name__}")
    if tuple(v.shape) != (n, 2):
        raise SpanetInputError(f"{name} must have shape ({n}, 2) ({labels} one-hot per crop), got {tuple(v.shape)}")
    if n == 0:
        return
    vf = v.float()
    if not bool(torch.isfinite(vf).all()):
        raise SpanetInputError(f"{name} contains NaN or infinite values")
    ok = ((vf == 0) | (vf == 1)).all(dim=1) & (vf.sum(dim=1) == 1)
    if not bool(ok.all()):
        bad = int((~ok).nonzero()[0, 0])
        raise SpanetInputError(
            f"{name}[{bad}] = {vf[bad].tolist()} is not a one-hot ({labels}): one 1 and one 0 per row"
        )


def _check_inputs(crops: torch.Tensor, env: torch.Tensor, size: torch.Tensor) -> None:
    if not isinstance(crops, torch.Tensor):
        raise SpanetInputError(
            f"crops must be a torch.Tensor of shape (N, 3, {CROP_SIZE}, {CROP_SIZE}), got {type(crops).__name__}"
        )
    validate_crops(crops)
    n = crops.shape[0]
    _check_one_hot("env", env, n, "isolated, wall")
    _check_one_hot("size", size, n, "bite_sized, not_bite_sized")
