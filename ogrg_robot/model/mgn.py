"""The Mask-conditioned Grasping Network (MGN): RGB + depth + grounding mask -> N grasp affordance maps.

Angle convention. Rotation k (k = 0..N-1, N = 6) is the grasp whose gripper closing direction
is at k * 180/N degrees (k * 30) in the image, counter-clockwise from the image x axis as seen
in the image: the convention of ``ogrg_robot.perception.PixelGrasp.angle``. The trunk scores
one canonical grasp, closing along the image x axis; for rotation k the input is turned by
-k*30 degrees (so that direction becomes horizontal), the trunk runs, and its output is turned
back by +k*30 degrees (VPG's scheme). The input is first padded to a square at least as large
as its diagonal so that no corner is cut off by the rotation. All N rotations run as one batch.

``forward`` returns logits (B, N, H, W); ``affordance`` the sigmoid A in [0, 1].
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import nn

from ogrg_robot.model.backbones import ResNetTrunk, load_resnet_weights
from ogrg_robot.model.config import MGNConfig, OGRGConfig

IN_CHANNELS = 5  # RGB (3, normalised) + depth (1, normalised) + mask (1, 0/1)


def rotation_grid(angles: torch.Tensor, size: int) -> torch.Tensor:
    """The grid_sample grid (len(angles), size, size, 2) that turns square images by ``angles``.

    Content turns counter-clockwise as seen: with y pointing down, a content point p lands at
    R p, R = [[cos, sin], [-sin, cos]], so the sampling grid needs the inverse [[cos, -sin], [sin, cos]].
    """
    c, s = torch.cos(angles), torch.sin(angles)
    zero = torch.zeros_like(c)
    theta = torch.stack([torch.stack([c, -s, zero], -1), torch.stack([s, c, zero], -1)], -2)
    return F.affine_grid(theta, [len(angles), 1, size, size], align_corners=False)


def rotate_images(x: torch.Tensor, angles: torch.Tensor | None, grid: torch.Tensor | None = None) -> torch.Tensor:
    """Turn each square image's content counter-clockwise (as seen) by ``angles`` radians about its centre.

    Outside samples are zero. ``grid`` (from rotation_grid) saves rebuilding it for fixed angles.
    """
    if x.shape[-1] != x.shape[-2]:
        raise ValueError("rotate_images needs square images (pad first)")
    if grid is None:
        if angles is None:
            raise ValueError("rotate_images needs the angles or their grid")
        grid = rotation_grid(angles.to(torch.float32), x.shape[-1])
    return F.grid_sample(x, grid.to(x.dtype), mode="bilinear", padding_mode="zeros", align_corners=False)


def padded_side(height: int, width: int, multiple: int = 32) -> int:
    """The side of the square canvas that holds the image under any rotation (its diagonal, rounded up)."""
    diag = math.ceil(math.hypot(height, width))
    return multiple * math.ceil(diag / multiple)


class GraspNet(nn.Module):
    """FCN grasp net: trunk levels merged top-down (1x1 laterals), then 3x3 conv + BN + ReLU and a 1x1 to one logit."""

    def __init__(self, widths: tuple[int, ...], channels: int):
        super().__init__()
        self.lateral = nn.ModuleList(nn.Conv2d(w, channels, 1, bias=False) for w in widths)
        self.bn_in = nn.BatchNorm2d(channels)
        self.conv = nn.Conv2d(channels, channels, 3, padding=1, bias=False)
        self.bn = nn.BatchNorm2d(channels)
        self.predict = nn.Conv2d(channels, 1, 1)

    def forward(self, feats: list[torch.Tensor]) -> torch.Tensor:
        y = self.lateral[3](feats[3])
        for lat, f in zip(self.lateral[2::-1], feats[2::-1]):
            y = F.interpolate(y, size=f.shape[-2:], mode="bilinear", align_corners=False) + lat(f)
        y = F.relu(self.bn_in(y), inplace=True)
        y = F.relu(self.bn(self.conv(y)), inplace=True)
        return self.predict(y)  # stride 4


class MGN(nn.Module):
    def __init__(self, config: MGNConfig, load_pretrained: bool = True):
        super().__init__()
        self.config = config
        self.trunk = ResNetTrunk(IN_CHANNELS, config.widths, config.blocks)
        self.grasp_net = GraspNet(config.widths, config.decoder_channels)
        self._grid_cache: dict = {}
        if config.weights and load_pretrained:
            load_resnet_weights(self.trunk, config.weights)

    @property
    def angles(self) -> torch.Tensor:
        """Closing-direction angle of each rotation, radians (k * pi / N)."""
        n = self.config.num_rotations
        return torch.arange(n, dtype=torch.float32) * (math.pi / n)

    def _grids(self, side: int, device: torch.device) -> tuple[torch.Tensor, torch.Tensor]:
        """Sampling grids for turning the padded input by -k*30 deg and the stride-4 output back (cached)."""
        key = (side, str(device))
        if self._grid_cache.get("key") != key:
            angles = self.angles
            self._grid_cache = {"key": key, "in": rotation_grid(-angles, side).to(device),
                                "back": rotation_grid(angles, side // 4).to(device)}
        return self._grid_cache["in"], self._grid_cache["back"]

    def canonical(self, x: torch.Tensor) -> torch.Tensor:
        """Logits (B, 1, H/4, W/4) of the canonical grasp (closing along image x) at every pixel."""
        return self.grasp_net(self.trunk(x))

    def forward(self, image: torch.Tensor, depth: torch.Tensor, mask: torch.Tensor,
                rotation: torch.Tensor | None = None) -> torch.Tensor:
        """Logits (B, N, H, W); with ``rotation`` (B,) only each sample's own rotation, (B, 1, H, W).

        Training labels one rotation per sample, so it needs only that one: N times less work.
        (An argument rather than a second method, so that DDP's wrapper still runs it.)
        """
        x = torch.cat([image, depth, mask.to(image.dtype)], dim=1)
        B, _, H, W = x.shape
        n = self.config.num_rotations
        side = padded_side(H, W)
        top, left = (side - H) // 2, (side - W) // 2
        x = F.pad(x, (left, side - W - left, top, side - H - top))
        turn_in, turn_back = self._grids(side, x.device)
        if rotation is None:  # every rotation of every sample, sample-major
            rotations = torch.arange(n, device=x.device).repeat(B)
            x = x.repeat_interleave(n, dim=0)
        else:
            rotations = rotation.long().to(x.device)
        y = self.canonical(rotate_images(x, None, turn_in[rotations]))
        if y.shape[-1] != turn_back.shape[1]:
            turn_back = rotation_grid(self.angles, y.shape[-1]).to(x.device)
        y = rotate_images(y, None, turn_back[rotations])
        y = F.interpolate(y, size=(side, side), mode="bilinear", align_corners=False)
        y = y[:, :, top : top + H, left : left + W]
        return y.reshape(B, -1, H, W)

    def affordance(self, image: torch.Tensor, depth: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        return torch.sigmoid(self.forward(image, depth, mask))


def angle_to_rotation(angle: float, num_rotations: int = 6) -> int:
    """The rotation index k whose closing direction k * pi / N is nearest to ``angle`` (radians, modulo pi).

    A closing direction and its opposite are the same grasp, so angles wrap at pi: 170 degrees is k = 0.
    """
    step = math.pi / num_rotations
    return int(round((angle % math.pi) / step)) % num_rotations


def build_mgn(preset: str | OGRGConfig | MGNConfig, load_pretrained: bool = True) -> MGN:
    """The MGN of a preset name (``tiny``, ``paper``...), of an OGRG config, or of an MGNConfig."""
    if isinstance(preset, MGNConfig):
        return MGN(preset, load_pretrained)
    from ogrg_robot.model.config import resolve_config

    return MGN(resolve_config(preset).mgn, load_pretrained)
