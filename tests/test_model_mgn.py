"""MGN: the rotation convention, corners surviving rotation, and the single-pixel weak-supervision loss."""

import math

import cv2
import numpy as np
import pytest
import torch
import torch.nn.functional as F

from ogrg_robot.model.losses import mgn_loss
from ogrg_robot.model.mgn import angle_to_rotation, build_mgn, padded_side, rotate_images

pytestmark = pytest.mark.usefixtures("one_torch_thread")
S = 96


def _bar(angle_deg: float, half_length: int = 22, thickness: int = 7) -> np.ndarray:
    """A bar through the image centre along ``angle_deg``, counter-clockwise as seen (y points down)."""
    a = math.radians(angle_deg)
    c = np.array([S / 2, S / 2])
    d = np.array([math.cos(a), -math.sin(a)]) * half_length
    img = np.zeros((S, S), np.uint8)
    cv2.line(img, tuple(int(round(v)) for v in c - d), tuple(int(round(v)) for v in c + d), 255, thickness)
    return img.astype(np.float32) / 255.0


def _closing_along_x(x: torch.Tensor) -> torch.Tensor:
    """A stand-in trunk that scores the canonical grasp: fingers closing along image x across a bar.

    Fires where the mask is long along y (object 8 px above and below) and narrow along x (free
    8 px left and right): a vertical bar, which a gripper closing horizontally can hold.
    """
    m = (x[:, 4:5] > 0.5).float()
    shift = lambda t, dy, dx: torch.roll(t, shifts=(dy, dx), dims=(2, 3))  # noqa: E731
    score = m * shift(m, 8, 0) * shift(m, -8, 0) * (1 - shift(m, 0, 8)) * (1 - shift(m, 0, -8))
    return F.avg_pool2d(score, 4) * 10.0


def test_rotate_images_turns_content_counter_clockwise_as_seen():
    img = torch.zeros(1, 1, 65, 65)
    img[0, 0, 32, 52] = 1.0  # 20 px right of the centre
    out = rotate_images(img, torch.tensor([math.radians(90.0)]))
    v, u = np.unravel_index(int(out[0, 0].argmax()), (65, 65))
    assert (u, v) == (32, 12)  # a quarter turn counter-clockwise as seen: now 20 px above the centre


@pytest.mark.parametrize("k", range(6))
def test_rotation_k_is_the_grasp_closing_at_k_times_30_degrees(k):
    mgn = build_mgn("tiny").eval()
    mgn.canonical = _closing_along_x
    # A gripper closing at angle theta grasps a bar lying perpendicular to it, at theta + 90 degrees.
    mask = torch.from_numpy(_bar(30.0 * k + 90.0))[None, None]
    with torch.no_grad():
        logits = mgn(torch.zeros(1, 3, S, S), torch.zeros(1, 1, S, S), mask)
    centre = logits[0, :, S // 2 - 3 : S // 2 + 4, S // 2 - 3 : S // 2 + 4].amax(dim=(1, 2))
    assert int(centre.argmax()) == k
    assert float(centre[k]) > 0.5 and float(centre[(k + 3) % 6]) < 0.05  # the perpendicular grasp scores nothing


def test_corners_survive_the_rotations():
    mgn = build_mgn("tiny").eval()
    mgn.canonical = lambda x: F.avg_pool2d(x[:, 4:5], 4)  # passes the mask channel through
    mask = torch.zeros(1, 1, S, S)
    for sl in [(slice(0, 12), slice(0, 12)), (slice(0, 12), slice(-12, None)), (slice(-12, None), slice(0, 12)),
               (slice(-12, None), slice(-12, None))]:
        mask[0, 0][sl] = 1.0
    with torch.no_grad():
        out = mgn(torch.zeros(1, 3, S, S), torch.zeros(1, 1, S, S), mask)
    assert padded_side(S, S) >= math.hypot(S, S)
    for k in range(6):
        for v, u in [(4, 4), (4, S - 5), (S - 5, 4), (S - 5, S - 5)]:
            assert float(out[0, k, v, u]) > 0.6, (k, v, u)
        assert float(out[0, k, S // 2, S // 2]) < 0.05


def test_mgn_loss_sees_only_the_labelled_pixel_and_rotation():
    g = torch.Generator().manual_seed(0)
    logits = torch.randn(3, 6, 40, 50, generator=g, requires_grad=True)
    u, v = torch.tensor([3, 20, 49]), torch.tensor([7, 39, 0])
    k, label = torch.tensor([0, 5, 2]), torch.tensor([1.0, 0.0, 1.0])
    loss = mgn_loss(logits, u, v, k, label)
    loss.backward()
    loss = float(loss.detach())
    labelled = torch.zeros_like(logits, dtype=torch.bool)
    labelled[torch.arange(3), k, v, u] = True
    assert (logits.grad[~labelled] == 0).all() and (logits.grad[labelled] != 0).all()
    # Changing every unlabelled pixel and rotation leaves the loss exactly as it was.
    other = torch.where(labelled, logits.detach(), torch.randn(logits.shape, generator=g) * 5)
    assert float(mgn_loss(other, u, v, k, label)) == float(loss)
    # ...and the labelled value matters: a confident correct prediction costs less.
    better = logits.detach().clone()
    better[torch.arange(3), k, v, u] = torch.tensor([8.0, -8.0, 8.0])
    assert float(mgn_loss(better, u, v, k, label)) < loss


@pytest.mark.parametrize("degrees,k", [(0, 0), (29, 1), (31, 1), (150, 5), (170, 0), (-30, 5), (-90, 3), (390, 1)])
def test_angles_map_to_the_nearest_rotation_modulo_180_degrees(degrees, k):
    assert angle_to_rotation(math.radians(degrees)) == k


def test_training_with_one_rotation_per_sample_gives_the_full_outputs_entries():
    torch.manual_seed(0)
    mgn = build_mgn("tiny", load_pretrained=False).eval()
    image, depth = torch.randn(3, 3, 64, 80), torch.randn(3, 1, 64, 80)
    mask = (torch.rand(3, 1, 64, 80) > 0.5).float()
    rotation = torch.tensor([0, 4, 2])
    with torch.no_grad():
        every = mgn(image, depth, mask)
        own = mgn(image, depth, mask, rotation=rotation)
    assert own.shape == (3, 1, 64, 80)
    for b, k in enumerate(rotation.tolist()):
        torch.testing.assert_close(own[b, 0], every[b, k], rtol=1e-4, atol=1e-5)
