"""The OGRG network: Swin + BERT (+ depth) fused by a Bi-Aligner after each Swin stage, and an FCN head.

One stage i (timm's ``layers[i]`` = patch merging + Swin blocks), as the paper describes it:

    f_in_v  = SwinStage_i(f_v of stage i-1)          (the fused features flow into the next stage)
    f_in_l  = BERT layer group i (f_l of stage i-1)  (bidirectional; see TextConfig.stage_layers)
    f_in_vd = f_in_v + f_d   (stage 1 only)
    f_back_v, f_back_l = BiAligner_i(f_in_vd, f_in_l)
    f_v = f_in_v + g_v(f_back_v);  f_l = f_in_l + g_l(f_back_l)

Head inputs V_i: f_v (RGS) or f_back_v (RGA). Ablations (config flags, same code):
``use_depth=False`` drops f_d; ``bidirectional=False`` runs the whole BERT first and never
updates it (LAVT); ``db=True`` leaves both backbones untouched and sends the gated fused
features to the next aligner instead (the visual ones through a patch-merging layer).

Parts that would feed nothing are not built: the last aligner has no language side (nothing
reads language after stage 4), and in RGA it has no visual gate (the head reads f_back_v).

Outputs (dict of (B, 1, S, S) tensors at the input size S): ``mask`` is one logit per pixel
(sigmoid -> probability of the referred object; the binary form of the 2-class cross-entropy).
RGS adds ``quality`` (Q in [0, 1]), ``sin2`` and ``cos2`` (sin 2θ, cos 2θ of the grasp angle θ,
counter-clockwise from the image x axis as seen in the image) and ``width`` (P: opening in
input pixels / config.width_scale_px), all raw regression outputs as in CROG.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import cast

import torch
from torch import nn

from ogrg_robot.errors import OgrgError
from ogrg_robot.model.aligner import BiAligner
from ogrg_robot.model.backbones import DepthBranch, TextEncoder, build_swin
from ogrg_robot.model.config import OGRGConfig, Task, resolve_config
from ogrg_robot.model.heads import FCNHead, upsample

RGS_OUTPUTS = ("mask", "quality", "sin2", "cos2", "width")
RGA_OUTPUTS = ("mask",)


@dataclass
class OGRGFeatures:
    """Per-stage features (visual NHWC, language (B, L, C_t)); used by the head and by tests."""

    visual_in: list[torch.Tensor]  # f_in_v: what the Swin stage produced
    visual: list[torch.Tensor]  # f_v = f_in_v + g(f_back_v)
    visual_back: list[torch.Tensor]  # f_back_v
    text_in: list[torch.Tensor]  # f_in_l: what the aligner read


POSITION_FREQUENCIES = (1, 2, 3, 4)


def position_grid(grid: int) -> torch.Tensor:
    """(grid, grid, 2 + 4 * len(POSITION_FREQUENCIES)) features of each patch centre's place in the image.

    x and y in [-1, 1] (x to the right, y down), then sin and cos of pi * k * x and pi * k * y.
    """
    c = (torch.arange(grid, dtype=torch.float32) + 0.5) / grid * 2 - 1
    y, x = torch.meshgrid(c, c, indexing="ij")
    feats = [x, y]
    for k in POSITION_FREQUENCIES:
        feats += [torch.sin(math.pi * k * x), torch.cos(math.pi * k * x),
                  torch.sin(math.pi * k * y), torch.cos(math.pi * k * y)]
    return torch.stack(feats, dim=-1)


class OGRG(nn.Module):
    def __init__(self, config: OGRGConfig, load_pretrained: bool = True):
        super().__init__()
        self.config = config
        cfg = config
        dims = cfg.swin.dims
        text_dim = cfg.text.hidden_size
        self.visual = build_swin(cfg.swin, cfg.image_size, cfg.visual_weights if load_pretrained else None)
        self.text = TextEncoder(cfg.text, load_weights=load_pretrained)
        self.depth = DepthBranch(cfg.depth, dims[0], load_weights=load_pretrained) if cfg.use_depth else None
        # The RGA head reads f_back_v, so the last stage's f_v (and its gate) would feed nothing.
        self.aligners = nn.ModuleList(
            BiAligner(d, text_dim, update_text=cfg.bidirectional and i < 3, gate_visual=cfg.task == "rgs" or i < 3)
            for i, d in enumerate(dims)
        )
        self.bypass_v: nn.ModuleList | None = None
        if cfg.db:
            from timm.models.swin_transformer import PatchMerging

            self.bypass_v = nn.ModuleList(PatchMerging(dims[i], dims[i + 1]) for i in range(3))
        self.outputs = RGS_OUTPUTS if cfg.task == "rgs" else RGA_OUTPUTS
        self.head = FCNHead(dims, cfg.head_channels, len(self.outputs))
        self.reference: nn.Conv2d | None = None
        if cfg.reference_head:
            reference = nn.Conv2d(cfg.head_channels[-1], 1, 1)
            # Zero weights (no gradient into the shared head at first) and a bias that predicts no object.
            nn.init.zeros_(reference.weight)
            nn.init.constant_(cast(torch.Tensor, reference.bias), -4.0)  # Conv2d has a bias by default
            self.reference = reference
        self.position: nn.Linear | None = None
        if cfg.position_features:
            self.position = nn.Linear(2 + 4 * len(POSITION_FREQUENCIES), dims[0])
            nn.init.zeros_(self.position.weight)  # starts as the plain network
            nn.init.zeros_(self.position.bias)

    # ------------------------------------------------------------------------------------
    def features(
        self,
        image: torch.Tensor,
        depth: torch.Tensor | None,
        input_ids: torch.Tensor,
        attention_mask: torch.Tensor,
        texts_per_image: int = 1,
        text_prefix: torch.Tensor | None = None,
    ) -> OGRGFeatures:
        """Work that reads one input alone runs once per distinct input: the depth branch, the patch
        embedding and Swin stage 1 once per image (each serves ``texts_per_image`` rows), and the
        BERT layers before the first aligner once per distinct text. The grounder's batches (texts x
        flipped views, many texts alike) run those parts once instead of once per row; results are unchanged.
        ``text_prefix``: ``self.text_prefix(input_ids, attention_mask)`` computed before (the grounder keeps it
        for an instruction asked again)."""
        cfg = self.config
        size = cfg.image_size
        if image.shape[-2:] != (size, size):
            raise OgrgError(f"OGRG input is {tuple(image.shape[-2:])}, the model was built for {size}x{size}: "
                            "preprocess frames with ogrg_robot.model.preprocess.prepare_frame")
        if self.depth is not None and depth is None:
            raise OgrgError("this OGRG model uses depth but none was given (use a '-nodepth' preset for RGB only)")
        if image.shape[0] * texts_per_image != input_ids.shape[0]:
            raise OgrgError(f"OGRG got {image.shape[0]} images for {input_ids.shape[0]} texts "
                            f"at {texts_per_image} texts per image")
        hidden = self.text_prefix(input_ids, attention_mask) if text_prefix is None else text_prefix
        return self.fused_features(image, depth, hidden, attention_mask, texts_per_image)

    def text_groups(self) -> tuple[int, ...]:
        """BERT layers run in each stage (the first group before the first aligner)."""
        cfg = self.config
        return tuple(cfg.text.layers_per_stage()) if cfg.bidirectional else (cfg.text.num_layers, 0, 0, 0)

    def text_prefix(self, input_ids: torch.Tensor, attention_mask: torch.Tensor) -> torch.Tensor:
        """The words' features before the first aligner (embedding + the first BERT group), one row per text:
        they read the text alone, so they run once per distinct text."""
        words_ids, words_mask, row_of = input_ids, attention_mask, None
        if input_ids.shape[0] > 1:
            words, row_of = torch.unique(torch.cat([input_ids, attention_mask.to(input_ids)], dim=1), dim=0,
                                         return_inverse=True)
            words_ids, words_mask = words[:, : input_ids.shape[1]], words[:, input_ids.shape[1]:]
        hidden = self.text.embed(words_ids)
        hidden = self.text.run_layers(hidden, self.text.layer_mask(hidden, words_mask), 0, self.text_groups()[0])
        return hidden if row_of is None else hidden[row_of]

    def fused_features(self, image: torch.Tensor, depth: torch.Tensor | None, hidden: torch.Tensor,
                       attention_mask: torch.Tensor, texts_per_image: int) -> OGRGFeatures:
        """The stages from the text prefix ``hidden`` (one row per text) on: see ``features``."""
        cfg = self.config
        text_mask = attention_mask.bool()
        f_d = self.depth(depth).permute(0, 2, 3, 1) if self.depth is not None and depth is not None else None
        groups = self.text_groups()
        mask4d = self.text.layer_mask(hidden, attention_mask)

        x = self.visual.patch_embed(image)  # (B, H/4, W/4, C_1)
        if self.position is not None:
            x = x + self.position(position_grid(x.shape[1]).to(x))  # a constant, cheap to rebuild
        first = groups[0]
        carry_v = carry_l = None  # db: gated fused features on their way to the next aligner
        feats = OGRGFeatures([], [], [], [])
        for i, (stage, aligner) in enumerate(zip(self.visual.layers, cast("list[BiAligner]", self.aligners))):
            f_in_v = stage(x)
            a_v = f_in_v if (i > 0 or f_d is None) else f_in_v + f_d
            if i == 0:  # from here on every row has its own text
                f_in_v, a_v = f_in_v.repeat(texts_per_image, 1, 1, 1), a_v.repeat(texts_per_image, 1, 1, 1)
            else:
                hidden = self.text.run_layers(hidden, mask4d, first, first + groups[i])
                first += groups[i]
            a_l = hidden
            if self.bypass_v is not None and i > 0:  # cfg.db
                a_v = a_v + self.bypass_v[i - 1](carry_v)
                if carry_l is not None:
                    a_l = a_l + carry_l
            f_back_v, f_back_l = aligner.fuse(a_v, a_l, text_mask)
            g_v = aligner.gated_v(f_back_v) if aligner.gate_v is not None else None
            f_v = f_in_v + g_v if g_v is not None else f_in_v
            g_l = aligner.gated_l(f_back_l, text_mask) if f_back_l is not None else None
            if cfg.db:
                x, carry_v, carry_l = f_in_v, g_v, g_l  # backbones stay plain
            else:
                x = f_v
                if g_l is not None:
                    hidden = hidden + g_l
            feats.visual_in.append(f_in_v)
            feats.visual.append(f_v)
            feats.visual_back.append(f_back_v)
            feats.text_in.append(a_l)
        return feats

    def forward(
        self,
        image: torch.Tensor,
        depth: torch.Tensor | None,
        input_ids: torch.Tensor,
        attention_mask: torch.Tensor,
        texts_per_image: int = 1,
        text_prefix: torch.Tensor | None = None,
    ) -> dict[str, torch.Tensor]:
        """``texts_per_image`` > 1: ``image`` and ``depth`` hold N images, each shared by that many texts:
        row ``t * N + v`` of ``input_ids`` reads image ``v``, so each image's text-free work runs once
        (see ``features``). Outputs have one row per text."""
        feats = self.features(image, depth, input_ids, attention_mask, texts_per_image, text_prefix)
        y = self.head.decode(self.head_inputs(feats))
        out = upsample(self.head.predict(y), image.shape[-2:])
        maps = {name: out[:, i : i + 1] for i, name in enumerate(self.outputs)}
        if self.reference is not None and self.training:  # only the auxiliary loss reads it
            maps["reference"] = upsample(self.reference(y), image.shape[-2:])
        return maps

    def head_inputs(self, feats: OGRGFeatures) -> list[torch.Tensor]:
        """V_i, what the head reads: f_v (RGS) or f_back_v (RGA)."""
        return feats.visual if self.config.task == "rgs" else feats.visual_back

    # ------------------------------------------------------------------------------------
    def parts(self) -> dict[str, list[nn.Module]]:
        """The model's parts, as `ogrg model info` counts them."""
        def present(*modules: nn.Module | None) -> list[nn.Module]:
            return [m for m in modules if m is not None]

        return {
            "visual": present(self.visual, self.position),
            "language": present(self.text),
            "depth": present(self.depth),
            "aligners": present(self.aligners, self.bypass_v),
            "head": present(self.head, self.reference),
        }


def build_ogrg(preset: str | OGRGConfig, task: Task | None = None, load_pretrained: bool = True) -> OGRG:
    """The OGRG model for a preset name (e.g. ``tiny-nodepth``) or a config.

    ``load_pretrained`` loads the backbone weights the config names (local paths only); pass
    False when a checkpoint will overwrite them anyway.
    """
    return OGRG(resolve_config(preset, task), load_pretrained=load_pretrained)


def optimizer_groups(model: OGRG, lr: float, pretrained_lr: float | None = None,
                     freeze_word_embeddings: bool = False) -> list[dict]:
    """AdamW parameter groups: pretrained backbones at ``pretrained_lr`` (default lr / 10), the rest at ``lr``.

    Which parts count as pretrained follows the config (text source, visual/depth weights).
    Fine-tuning a pretrained BERT at the new layers' rate wrecks it: on the 8-sample learning test
    lr 1e-3 everywhere oscillates, 1e-3 / 1e-4 with gradient-norm clipping at 1.0 converges in
    60-130 steps over seeds (without clipping some runs swing back to IoU 0). ``freeze_word_embeddings`` keeps the
    (large, rarely useful to tune) vocabulary table fixed, which halves the optimiser's work on CPU.
    """
    cfg = model.config
    pretrained_lr = lr / 10 if pretrained_lr is None else pretrained_lr
    if freeze_word_embeddings:
        model.text.bert.embeddings.word_embeddings.weight.requires_grad_(False)
    pretrained: list[nn.Module] = []
    if cfg.text.source is not None:
        pretrained.append(model.text)
    if cfg.visual_weights:
        pretrained.append(model.visual)
    if cfg.depth.weights and model.depth is not None:
        pretrained.append(model.depth.trunk)
    slow = {id(p) for m in pretrained for p in m.parameters()}
    params = [p for p in model.parameters() if p.requires_grad]
    groups = [{"params": [p for p in params if id(p) not in slow], "lr": lr}]
    if slow:
        groups.append({"params": [p for p in params if id(p) in slow], "lr": pretrained_lr})
    return groups
