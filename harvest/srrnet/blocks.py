"""Building blocks of the YOLO11-style SRR-Net, written from the published architecture description.

All blocks take and return NCHW float tensors. Channel counts are given after width scaling
(model.py does the scaling). ``fuse_conv_bn`` folds BatchNorm into the preceding convolution for
inference; ``fuse_model`` applies it to every :class:`Conv` in a model.
"""

from __future__ import annotations

import math

import torch
from torch import nn

# BatchNorm settings used by YOLO-family detectors: a small eps and a slow running-stat update
# (momentum 0.03) keep statistics stable with the small batches detection training uses.
BN_EPS = 1e-3
BN_MOMENTUM = 0.03


class Conv(nn.Module):
    """Conv2d (no bias) → BatchNorm → SiLU, 'same' padding for odd kernels.

    Args:
        c_in, c_out: channels. k: kernel size. s: stride. g: groups. act: apply SiLU.
    Shapes: (B, c_in, H, W) → (B, c_out, ceil(H/s), ceil(W/s)).
    """

    def __init__(self, c_in: int, c_out: int, k: int = 1, s: int = 1, g: int = 1, act: bool = True):
        super().__init__()
        self.conv = nn.Conv2d(c_in, c_out, k, s, k // 2, groups=g, bias=False)
        self.bn = nn.BatchNorm2d(c_out, eps=BN_EPS, momentum=BN_MOMENTUM)
        self.act = nn.SiLU() if act else nn.Identity()

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.act(self.bn(self.conv(x)))

    def fuse(self) -> None:
        """Fold the BatchNorm into the convolution (inference only); the BN becomes Identity."""
        if isinstance(self.bn, nn.BatchNorm2d):
            self.conv = fuse_conv_bn(self.conv, self.bn)
            self.bn = nn.Identity()


def DWConv(c_in: int, c_out: int, k: int = 3, s: int = 1, act: bool = True) -> Conv:
    """Depthwise convolution (groups = gcd(c_in, c_out)) with BN and SiLU."""
    return Conv(c_in, c_out, k, s, g=math.gcd(c_in, c_out), act=act)


def fuse_conv_bn(conv: nn.Conv2d, bn: nn.BatchNorm2d) -> nn.Conv2d:
    """A new Conv2d equal to ``bn(conv(x))`` in eval mode: w' = w·γ/σ, b' = (b − μ)·γ/σ + β."""
    fused = nn.Conv2d(conv.in_channels, conv.out_channels, conv.kernel_size, conv.stride, conv.padding,
                      conv.dilation, conv.groups, bias=True).to(conv.weight.device)
    with torch.no_grad():
        scale = bn.weight / torch.sqrt(bn.running_var + bn.eps)
        fused.weight.copy_(conv.weight * scale.reshape(-1, 1, 1, 1))
        bias = conv.bias if conv.bias is not None else torch.zeros_like(bn.running_mean)
        fused.bias.copy_((bias - bn.running_mean) * scale + bn.bias)
    fused.requires_grad_(False)
    return fused


def fuse_model(model: nn.Module, subpixel: bool = True) -> nn.Module:
    """Fuse every Conv-BN pair in ``model`` in place (call after ``model.eval()``); returns it.
    ``subpixel``: also give each :class:`Proto` its sub-pixel tail (False: the architecture as
    defined, BatchNorm folded only, e.g. to count its FLOPs)."""
    kinds = (Conv, Proto) if subpixel else (Conv,)
    for module in list(model.modules()):
        if isinstance(module, kinds):
            module.fuse()
    return model


class Bottleneck(nn.Module):
    """Two convolutions with an optional residual: x + cv2(cv1(x)) when shapes match.

    Args:
        c_in, c_out: channels. shortcut: add the input. k: the two kernel sizes.
        e: hidden channels as a fraction of ``c_out``.
    """

    def __init__(self, c_in: int, c_out: int, shortcut: bool = True, k: tuple[int, int] = (3, 3), e: float = 0.5):
        super().__init__()
        hidden = int(c_out * e)
        self.cv1 = Conv(c_in, hidden, k[0])
        self.cv2 = Conv(hidden, c_out, k[1])
        self.add = shortcut and c_in == c_out

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        y = self.cv2(self.cv1(x))
        return x + y if self.add else y


class C3k(nn.Module):
    """CSP block with two branches; one runs ``n`` k×k bottlenecks, then both are merged by a 1×1 conv
    (cross-stage partial connections: Wang et al. 2020, "CSPNet", CVPR Workshops)."""

    def __init__(self, c_in: int, c_out: int, n: int = 2, shortcut: bool = True, e: float = 0.5, k: int = 3):
        super().__init__()
        hidden = int(c_out * e)
        self.cv1 = Conv(c_in, hidden, 1)
        self.cv2 = Conv(c_in, hidden, 1)
        self.cv3 = Conv(2 * hidden, c_out, 1)
        self.m = nn.Sequential(*(Bottleneck(hidden, hidden, shortcut, (k, k), e=1.0) for _ in range(n)))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.cv3(torch.cat((self.m(self.cv1(x)), self.cv2(x)), 1))


class C3k2(nn.Module):
    """YOLO11's CSP block: split a 1×1 conv's output in two halves, chain ``n`` inner blocks on the
    second half, keep every intermediate, and merge all with a 1×1 conv (a "C2f" layout: CSPNet's
    split, Wang et al. 2020, with ELAN's aggregation of every intermediate output, Wang, Liao &
    Yeh 2022, "Designing Network Design Strategies Through Gradient Path Analysis").

    Args:
        c_in, c_out: channels. n: inner blocks. c3k: inner blocks are :class:`C3k` (else
            :class:`Bottleneck`). e: split width as a fraction of ``c_out``. shortcut: residuals.
        attn: inner blocks are a :class:`Bottleneck` followed by a :class:`PSABlock` (self-attention,
            64 channels per head; YOLO26's last neck block); overrides ``c3k``.
    """

    def __init__(self, c_in: int, c_out: int, n: int = 1, c3k: bool = False, e: float = 0.5, shortcut: bool = True,
                 attn: bool = False):
        super().__init__()
        self.hidden = int(c_out * e)
        self.cv1 = Conv(c_in, 2 * self.hidden, 1)
        self.cv2 = Conv((2 + n) * self.hidden, c_out, 1)
        self.m = nn.ModuleList(self._inner(c3k, shortcut, attn) for _ in range(n))

    def _inner(self, c3k: bool, shortcut: bool, attn: bool) -> nn.Module:
        h = self.hidden
        if attn:
            return nn.Sequential(Bottleneck(h, h, shortcut), PSABlock(h, 0.5, max(h // 64, 1)))
        return C3k(h, h, 2, shortcut) if c3k else Bottleneck(h, h, shortcut)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        parts = list(self.cv1(x).chunk(2, 1))
        for block in self.m:
            parts.append(block(parts[-1]))
        return self.cv2(torch.cat(parts, 1))


class SPPF(nn.Module):
    """Spatial pyramid pooling, fast: ``n`` chained k×k max-pools (receptive fields k, 2k−1, 3k−2 for
    n = 3), all stages concatenated and merged by a 1×1 conv: the pooling pyramid of He et al. 2015
    ("Spatial Pyramid Pooling in Deep Convolutional Networks for Visual Recognition", TPAMI) at
    stride 1, the larger windows computed as repeated small ones.

    Args:
        c_in, c_out: channels. k: pooling kernel. n: chained pools.
        shortcut: add the input to the output when ``c_in == c_out`` (YOLO26).
        act_first: SiLU after the first 1×1 conv (YOLO11); YOLO26 keeps it linear, so the pools see
            the unclipped projection.
    Shapes: (B, c_in, H, W) → (B, c_out, H, W).
    """

    def __init__(self, c_in: int, c_out: int, k: int = 5, n: int = 3, shortcut: bool = False,
                 act_first: bool = True):
        super().__init__()
        hidden = c_in // 2
        self.n = n
        self.add = shortcut and c_in == c_out
        self.cv1 = Conv(c_in, hidden, 1, act=act_first)
        self.cv2 = Conv(hidden * (n + 1), c_out, 1)
        self.pool = nn.MaxPool2d(k, 1, k // 2)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        y = [self.cv1(x)]
        for _ in range(self.n):
            y.append(self.pool(y[-1]))
        out = self.cv2(torch.cat(y, 1))
        return out + x if self.add else out


class Attention(nn.Module):
    """Multi-head self-attention over all H·W positions, plus a depthwise 3×3 conv of the values
    as a positional term: (B, C, H, W) → (B, C, H, W).

    Follows the position-sensitive attention block (PSA) that the YOLO11 documentation describes
    for its C2PSA stage, itself scaled dot-product attention (Vaswani et al. 2017, "Attention Is
    All You Need"): softmax(Q·Kᵀ / √d_k)·V per head, with one 1×1 conv producing Q, K and V and
    one 1×1 conv projecting the result. Queries and keys are ``attn_ratio`` times narrower than
    the values (d_k = attn_ratio · C / heads) to save compute on the N×N score matrix.

    Args:
        dim: channels C (divisible by ``num_heads``). num_heads: attention heads.
        attn_ratio: query/key width per head as a fraction of the value width per head.
    """

    def __init__(self, dim: int, num_heads: int = 8, attn_ratio: float = 0.5):
        super().__init__()
        value_width = dim // num_heads  # channels per head of V (and of the output)
        query_width = int(value_width * attn_ratio)  # channels per head of Q and of K
        # per head the qkv conv emits [Q | K | V] stacked on the channel axis
        self.widths = (query_width, query_width, value_width)
        self.num_heads = num_heads
        self.temperature = math.sqrt(query_width)  # √d_k of scaled dot-product attention
        # creation order qkv → proj → pe is kept: it fixes the initial weights a seed gives
        self.qkv = Conv(dim, num_heads * sum(self.widths), 1, act=False)
        self.proj = Conv(dim, dim, 1, act=False)
        self.pe = Conv(dim, dim, 3, g=dim, act=False)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        b, c, h, w = x.shape
        per_head = self.qkv(x).reshape(b, self.num_heads, sum(self.widths), h * w)
        queries, keys, values = per_head.split(self.widths, dim=2)  # (B, heads, d, N) each
        # token-major layout: (B, heads, N, d); scores (B, heads, N, N), each row sums to 1 over keys
        queries, keys, values = (t.transpose(-2, -1) for t in (queries, keys, values))
        weights = torch.softmax(queries @ keys.transpose(-2, -1) / self.temperature, dim=-1)
        mixed = (weights @ values).transpose(-2, -1).reshape(b, c, h, w)
        positional = self.pe(values.transpose(-2, -1).reshape(b, c, h, w))
        return self.proj(mixed + positional)


class PSABlock(nn.Module):
    """Attention then a 2× feed-forward of 1×1 convs, each with a residual."""

    def __init__(self, dim: int, attn_ratio: float = 0.5, num_heads: int = 4):
        super().__init__()
        self.attn = Attention(dim, num_heads, attn_ratio)
        self.ffn = nn.Sequential(Conv(dim, dim * 2, 1), Conv(dim * 2, dim, 1, act=False))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = x + self.attn(x)
        return x + self.ffn(x)


class C2PSA(nn.Module):
    """Split channels in half; run ``n`` :class:`PSABlock` on one half (64 channels per head); merge."""

    def __init__(self, c_in: int, c_out: int, n: int = 1, e: float = 0.5):
        super().__init__()
        if c_in != c_out:
            raise ValueError(f"C2PSA keeps the channel count; got {c_in} → {c_out}")
        self.hidden = int(c_in * e)
        self.cv1 = Conv(c_in, 2 * self.hidden, 1)
        self.cv2 = Conv(2 * self.hidden, c_in, 1)
        self.m = nn.Sequential(*(PSABlock(self.hidden, 0.5, max(self.hidden // 64, 1)) for _ in range(n)))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        a, b = self.cv1(x).split((self.hidden, self.hidden), dim=1)
        return self.cv2(torch.cat((a, self.m(b)), 1))


class DFL(nn.Module):
    """Decodes Distribution Focal Loss box logits into distances: softmax over ``reg_max`` bins per
    box side, then the expected bin index Σ k·p_k (Li et al. 2020, "Generalized Focal Loss",
    arXiv:2006.04388: the box side as a general distribution, read out by its integral).

    The expectation is a fixed, untrained 1×1 conv whose weights are the bin indices 0..reg_max−1,
    so exported graphs carry it as an ordinary conv with a module tensor (see export/wrappers.py).
    Shapes: (B, 4·reg_max, A) → (B, 4, A), distances in stride units.
    """

    def __init__(self, reg_max: int = 16):
        super().__init__()
        self.reg_max = reg_max
        self.conv = nn.Conv2d(reg_max, 1, 1, bias=False).requires_grad_(False)
        with torch.no_grad():
            self.conv.weight.copy_(torch.arange(reg_max, dtype=torch.float32).view(1, reg_max, 1, 1))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        b, _, a = x.shape
        # one distribution per (image, side): the bins become the conv's channel axis and the
        # anchors its height, so no transpose is needed: (B·4, reg_max, A, 1)
        per_side = x.reshape(b * 4, self.reg_max, a, 1).softmax(dim=1)
        return self.conv(per_side).reshape(b, 4, a)


class Upsample2x(nn.ConvTranspose2d):
    """2×2 stride-2 transposed convolution (learned 2× upsampling), parameters as ``nn.ConvTranspose2d``.

    The 2×2 output blocks do not overlap, so out[o, 2i+a, 2j+b] = Σ_c x[c, i, j]·w[c, o, a, b] + bias[o]
    is a 1×1 convolution to 4·c_out channels (ordered o, a, b) followed by a pixel shuffle. Eval
    mode computes it that way: the same numbers (to float rounding), about half the CPU time,
    because oneDNN's transposed convolution copies its whole output into NCHW once more (measured
    at 64×160×160: ~21 ms vs ~11 ms on 2 threads). Training keeps the native op.
    Shapes: (B, c_in, H, W) → (B, c_out, 2H, 2W).
    """

    def __init__(self, c_in: int, c_out: int):
        super().__init__(c_in, c_out, 2, 2, 0, bias=True)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if self.training:
            return super().forward(x)
        # (c_in, c_out, 2, 2) → (c_out·4, c_in, 1, 1): output channel o·4 + a·2 + b, as pixel_shuffle reads it
        weight = self.weight.permute(1, 2, 3, 0).reshape(-1, self.in_channels, 1, 1)
        y = nn.functional.conv2d(x, weight, self.bias.repeat_interleave(4))
        b, _, h, w = y.shape
        # pixel_shuffle(y, 2) as one strided copy (about twice as fast as the op on the CPU)
        return y.reshape(b, -1, 2, 2, h, w).permute(0, 1, 4, 2, 5, 3).reshape(b, -1, 2 * h, 2 * w)


class Proto(nn.Module):
    """Mask prototypes: 3×3 conv, 2× transposed-conv upsampling, 3×3 conv, 1×1 conv to ``num_masks``
    (prototype masks combined by per-instance coefficients: Bolya et al. 2019, "YOLACT", ICCV).

    :meth:`fuse` (inference) folds the BatchNorms and replaces upsampling + 3×3 conv + 1×1 conv by
    the exact sub-pixel form :class:`SubPixelTail`, computed at the low resolution.
    Shapes: (B, c_in, H/8, W/8) → (B, num_masks, H/4, W/4).
    """

    def __init__(self, c_in: int, hidden: int = 256, num_masks: int = 32):
        super().__init__()
        self.cv1 = Conv(c_in, hidden, 3)
        self.upsample = Upsample2x(hidden, hidden)
        self.cv2 = Conv(hidden, hidden, 3)
        self.cv3 = Conv(hidden, num_masks, 1)
        self.tail: SubPixelTail | None = None

    def fuse(self) -> None:
        """Fold BatchNorms and build the sub-pixel tail (inference only; idempotent)."""
        for conv in (self.cv1, self.cv2, self.cv3):
            conv.fuse()
        if self.tail is None:
            self.tail = SubPixelTail(self.upsample, self.cv2, self.cv3)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = self.cv1(x)
        if self.tail is not None and not self.training:
            return self.tail(x)
        return self.cv3(self.cv2(self.upsample(x)))


class Proto26(nn.Module):
    """YOLO26's multi-scale mask prototypes, with a semantic-segmentation branch for training.

    P4 and P5 are each projected to P3's channels (1×1 conv), upsampled to stride 8 (nearest, by the
    fixed factors 2 and 4) and added to P3; a 3×3 conv to ``hidden`` channels feeds a
    :class:`Proto` (3×3 conv, 2× upsampling, 3×3 conv, 1×1 conv → ``num_masks`` at stride 4). The
    semantic branch (3×3 conv, 3×3 conv, 1×1 conv → ``num_classes`` logits) reads the same merged
    stride-8 map; it only serves an auxiliary training loss and :meth:`drop_semantic` removes it.

    Args:
        channels: (c3, c4, c5) of the head's input levels. hidden: prototype width.
        num_masks: prototypes. num_classes: semantic logits.
    Shapes: [(B, c3, H/8, W/8), (B, c4, H/16, W/16), (B, c5, H/32, W/32)] →
        protos (B, num_masks, H/4, W/4); semantic logits (B, num_classes, H/8, W/8).
    """

    def __init__(self, channels: tuple[int, ...], hidden: int = 256, num_masks: int = 32, num_classes: int = 2):
        super().__init__()
        self.refine = nn.ModuleList(Conv(c, channels[0], 1) for c in channels[1:])
        self.merge_conv = Conv(channels[0], hidden, 3)
        self.proto = Proto(hidden, hidden, num_masks)
        self.semantic: nn.Module | None = nn.Sequential(
            Conv(channels[0], hidden, 3), Conv(hidden, hidden, 3), nn.Conv2d(hidden, num_classes, 1))

    def merge(self, feats: list[torch.Tensor]) -> torch.Tensor:
        """P3 + upsampled projections of the coarser levels: (B, c3, H/8, W/8)."""
        merged = feats[0]
        for level, (refine, f) in enumerate(zip(self.refine, feats[1:]), start=1):
            # a constant factor (not the target size) keeps the graph shape-generic for export
            merged = merged + nn.functional.interpolate(refine(f), scale_factor=float(2 ** level), mode="nearest")
        return merged

    def forward(self, feats: list[torch.Tensor]) -> torch.Tensor:
        return self.proto(self.merge_conv(self.merge(feats)))

    def forward_with_semantic(self, feats: list[torch.Tensor]) -> tuple[torch.Tensor, torch.Tensor]:
        """(protos, semantic logits); requires the semantic branch (not dropped)."""
        merged = self.merge(feats)
        return self.proto(self.merge_conv(merged)), self.semantic(merged)

    def drop_semantic(self) -> None:
        """Remove the training-only semantic branch (inference form)."""
        self.semantic = None


# For output phase a (row 2i + a) and tap u of a 3×3 kernel at high resolution: the low-resolution
# row offset dp and the upsampling phase q that the tap reads (row 2i + a + u − 1 = 2(i + dp) + q).
_SUBPIXEL_TAPS = {0: ((-1, 1), (0, 0), (0, 1)), 1: ((0, 0), (0, 1), (1, 0))}


class SubPixelTail(nn.Module):
    """``cv3(cv2(upsample(x)))`` of :class:`Proto` computed at the input resolution, exactly.

    The 2×2 stride-2 upsampling is linear and its output blocks do not overlap, so each of the four
    output phases (a, b) of "upsample, then 3×3 conv" is itself a 3×3 conv of the low-resolution
    input: K'[(a, b, o), k, dp, dr] = Σ K[o, c, u, v]·W_up[k, c, q, s] over the taps (u, v) that
    land on (dp, q), (dr, s) (``_SUBPIXEL_TAPS``). The upsampling bias enters through every tap
    that lies inside the image; the interior sum is folded into the conv bias and the taps that
    fall off the border (zero padding at high resolution) are subtracted on the edge rows and
    columns. SiLU and the 1×1 conv act per pixel, so they run per phase (a grouped 1×1 conv), and
    one rearrangement interleaves the phases into (B, num_masks, 2H, 2W) at the end. The same
    arithmetic as the three layers (to float rounding), with no 4×-sized intermediate maps: at
    n, 640 px on 2 CPU threads the prototype branch takes ~20 ms instead of ~30 ms in NCHW, ~12 ms
    instead of ~13 ms in channels_last.
    Requires ``cv2`` and ``cv3`` fused (plain conv + bias + SiLU).
    """

    def __init__(self, upsample: nn.ConvTranspose2d, cv2: Conv, cv3: Conv):
        super().__init__()
        with torch.no_grad():
            w_up, b_up = upsample.weight.float(), upsample.bias.float()  # (k, c, 2, 2), (c,)
            k3, b3 = cv2.conv.weight.float(), cv2.conv.bias.float()  # (o, c, 3, 3), (o,)
            out, c_in = k3.shape[0], w_up.shape[0]
            weight = torch.zeros(2, 2, out, c_in, 3, 3, device=k3.device)
            for a in range(2):
                for b in range(2):
                    for u, (dp, q) in enumerate(_SUBPIXEL_TAPS[a]):
                        for v, (dr, s) in enumerate(_SUBPIXEL_TAPS[b]):
                            weight[a, b, :, :, dp + 1, dr + 1] += k3[:, :, u, v] @ w_up[:, :, q, s].T
            tap_bias = torch.einsum("ocuv,c->ouv", k3, b_up)  # (o, 3, 3): the upsampling bias per tap
            dtype = cv2.conv.weight.dtype
            self.up = nn.Conv2d(c_in, 4 * out, 3, 1, 1).to(k3.device)
            self.up.weight.copy_(weight.reshape(4 * out, c_in, 3, 3))
            self.up.bias.copy_((b3 + tap_bias.sum((1, 2))).repeat(4))
            w1 = cv3.conv.weight  # (m, o, 1, 1)
            self.out = nn.Conv2d(4 * out, 4 * w1.shape[0], 1, groups=4).to(k3.device)
            self.out.weight.copy_(w1.repeat(4, 1, 1, 1))
            self.out.bias.copy_(cv3.conv.bias.repeat(4))
            self.to(dtype)
        self.requires_grad_(False)
        self.hidden, self.num_masks = out, w1.shape[0]
        # what the taps off each border would have added: row u = 0 (top) / 2 (bottom), column
        # v = 0 (left) / 2 (right), and the corner taps subtracted twice by a row and a column
        self.register_buffer("edge_rows", tap_bias.sum(2)[:, ::2].T.contiguous().to(dtype), persistent=False)
        self.register_buffer("edge_cols", tap_bias.sum(1)[:, ::2].T.contiguous().to(dtype), persistent=False)
        self.register_buffer("corners", tap_bias[:, ::2, ::2].permute(1, 2, 0).contiguous().to(dtype),
                             persistent=False)
        # the same correction as a 3×3 conv of a map of ones (zero outside, like the low-resolution
        # input): phase (a, b) gets the taps that land inside, minus the interior sum folded into
        # the bias, i.e. minus the taps off the border. Not used here: it is the form exported
        # graphs take instead of the in-place writes (harvest.export.wrappers.SubPixelTailExport).
        border = torch.zeros(2, 2, out, 1, 3, 3, device=k3.device)
        for a in range(2):
            for b in range(2):
                for u, (dp, _) in enumerate(_SUBPIXEL_TAPS[a]):
                    for v, (dr, _) in enumerate(_SUBPIXEL_TAPS[b]):
                        border[a, b, :, 0, dp + 1, dr + 1] += tap_bias[:, u, v]
        self.register_buffer("border_taps", border.reshape(4 * out, 1, 3, 3).to(dtype), persistent=False)
        self.register_buffer("border_bias", -tap_bias.sum((1, 2)).repeat(4).to(dtype), persistent=False)
        self.act = nn.SiLU()

    def _subtract_edges(self, z: torch.Tensor, h: int, w: int) -> None:
        """In place: remove the upsampling-bias taps that fall off the border (edge rows/columns)."""
        o = self.hidden

        def phase(a: int, b: int) -> torch.Tensor:
            return z[:, (2 * a + b) * o:(2 * a + b + 1) * o]

        for a, row in ((0, 0), (1, h - 1)):  # top edge: phase a = 0, row 0; bottom: a = 1, row H − 1
            for b in range(2):
                phase(a, b)[:, :, row, :] -= self.edge_rows[a].view(1, o, 1)
        for b, col in ((0, 0), (1, w - 1)):
            for a in range(2):
                phase(a, b)[:, :, :, col] -= self.edge_cols[b].view(1, o, 1)
        for a, row in ((0, 0), (1, h - 1)):
            for b, col in ((0, 0), (1, w - 1)):
                phase(a, b)[:, :, row, col] += self.corners[a, b].view(1, o)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        z = self.up(x)  # (B, 4·o, H, W): channel (2a + b)·o + p is phase (a, b), channel p
        h, w = z.shape[2], z.shape[3]
        m = self.num_masks
        self._subtract_edges(z, h, w)
        z = self.act(self.out(self.act(z)))  # (B, 4·m, H, W), phases major
        if z.is_contiguous():
            z = z.view(z.shape[0], 2, 2, m, h, w).permute(0, 3, 4, 1, 5, 2)
        else:  # channels_last: memory is (B, H, W, a, b, m)
            z = z.permute(0, 2, 3, 1).reshape(z.shape[0], h, w, 2, 2, m).permute(0, 5, 1, 3, 2, 4)
        return z.reshape(z.shape[0], m, 2 * h, 2 * w).contiguous()  # one copy, NCHW-contiguous

