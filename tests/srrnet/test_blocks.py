"""Blocks: output shapes, Conv-BN fusion, DFL decoding."""

import pytest
import torch

from harvest.srrnet.blocks import (C2PSA, C3k, C3k2, DFL, SPPF, Attention, Bottleneck, Conv, DWConv, PSABlock, Proto,
                                   fuse_conv_bn, fuse_model)


def _randomise_bn(module):
    """Give every BatchNorm non-trivial statistics so fusion is actually tested."""
    g = torch.Generator().manual_seed(0)
    for m in module.modules():
        if isinstance(m, torch.nn.BatchNorm2d):
            m.running_mean.copy_(torch.randn(m.num_features, generator=g) * 0.5)
            m.running_var.copy_(torch.rand(m.num_features, generator=g) + 0.5)
            m.weight.data.copy_(torch.randn(m.num_features, generator=g))
            m.bias.data.copy_(torch.randn(m.num_features, generator=g))


@pytest.mark.parametrize("block, c_in, c_out, stride", [
    (lambda: Conv(8, 16, 3, 2), 8, 16, 2),
    (lambda: DWConv(16, 16, 3), 16, 16, 1),
    (lambda: Bottleneck(16, 16), 16, 16, 1),
    (lambda: C3k(16, 24, 2), 16, 24, 1),
    (lambda: C3k2(16, 32, 2, c3k=False, e=0.25), 16, 32, 1),
    (lambda: C3k2(16, 32, 1, c3k=True), 16, 32, 1),
    (lambda: SPPF(32, 16), 32, 16, 1),
    (lambda: C2PSA(128, 128, 1), 128, 128, 1),
])
def test_block_shapes(block, c_in, c_out, stride):
    y = block()(torch.randn(2, c_in, 16, 12))
    assert y.shape == (2, c_out, 16 // stride, 12 // stride)


def test_attention_and_psa_keep_shape():
    x = torch.randn(1, 64, 5, 7)
    assert Attention(64, num_heads=2).forward(x).shape == x.shape
    assert PSABlock(64, num_heads=1)(x).shape == x.shape


def test_c3k2_uses_c3k_inner_blocks_when_asked():
    assert all(isinstance(m, C3k) for m in C3k2(16, 16, 2, c3k=True).m)
    assert all(isinstance(m, Bottleneck) for m in C3k2(16, 16, 2, c3k=False).m)


def test_proto_doubles_resolution():
    y = Proto(16, hidden=8, num_masks=32)(torch.randn(1, 16, 8, 10))
    assert y.shape == (1, 32, 16, 20)


@pytest.mark.parametrize("size", [(1, 1), (2, 3), (5, 4), (8, 10)])
def test_fused_proto_subpixel_tail_equals_upsample_then_convs(size):
    """The sub-pixel tail is the same function as transposed conv → 3×3 conv → 1×1 conv, borders
    included (a random upsampling bias makes the off-border taps matter), in either memory layout."""
    proto = Proto(6, hidden=8, num_masks=5)
    _randomise_bn(proto)
    with torch.no_grad():
        proto.upsample.bias.normal_(generator=torch.Generator().manual_seed(1))
    proto.eval()
    x = torch.randn(2, 6, *size)
    with torch.no_grad():
        expected = proto(x)
        proto.fuse()
        assert proto.tail is not None
        got = proto(x)
        got_cl = proto.to(memory_format=torch.channels_last)(x.contiguous(memory_format=torch.channels_last))
    assert got.shape == (2, 5, 2 * size[0], 2 * size[1]) and got.is_contiguous() and got_cl.is_contiguous()
    torch.testing.assert_close(got, expected, atol=1e-5, rtol=1e-5)
    torch.testing.assert_close(got_cl, expected, atol=1e-5, rtol=1e-5)


def test_subpixel_border_taps_equal_the_in_place_edge_fix():
    """The tail's border taps (a 3×3 conv of a map of ones, the form exported graphs use:
    harvest.export.wrappers.SubPixelTailExport) correct exactly what the in-place fix does."""
    proto = Proto(4, hidden=3, num_masks=2)
    with torch.no_grad():
        proto.upsample.bias.normal_(generator=torch.Generator().manual_seed(2))
    proto.eval().fuse()
    tail = proto.tail
    for h, w in [(1, 1), (3, 5)]:
        z = torch.randn(1, 12, h, w)
        fixed = z.clone()
        tail._subtract_edges(fixed, h, w)
        correction = torch.nn.functional.conv2d(torch.ones(1, 1, h, w), tail.border_taps, tail.border_bias, padding=1)
        torch.testing.assert_close(z + correction, fixed)


def test_fuse_conv_bn_matches_eval_output():
    conv = torch.nn.Conv2d(4, 6, 3, 1, 1, bias=True)
    bn = torch.nn.BatchNorm2d(6)
    _randomise_bn(bn)
    bn.eval()
    x = torch.randn(2, 4, 9, 9)
    torch.testing.assert_close(fuse_conv_bn(conv, bn)(x), bn(conv(x)), atol=1e-5, rtol=1e-5)


def test_fuse_model_same_output():
    block = torch.nn.Sequential(Conv(3, 16, 3, 2), C3k2(16, 16, 1, c3k=True), SPPF(16, 16))
    _randomise_bn(block)
    block.eval()
    x = torch.randn(1, 3, 32, 32)
    expected = block(x)
    fuse_model(block)
    assert not any(isinstance(m, torch.nn.BatchNorm2d) for m in block.modules())
    torch.testing.assert_close(block(x), expected, atol=1e-4, rtol=1e-4)


def test_dfl_expectation_of_peaked_logits_is_the_bin():
    dfl = DFL(16)
    logits = torch.full((1, 4, 16, 3), -50.0)
    bins = torch.tensor([[0, 3, 15], [7, 7, 7], [1, 2, 3], [15, 0, 9]])
    for side in range(4):
        for a in range(3):
            logits[0, side, bins[side, a], a] = 50.0
    out = dfl(logits.view(1, 64, 3))
    torch.testing.assert_close(out[0], bins.float())
    assert not any(p.requires_grad for p in dfl.parameters())
