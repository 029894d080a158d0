"""Precise BatchNorm statistics (engine/batchnorm.py): what the recomputation writes, what it leaves."""

from __future__ import annotations

import torch
from torch import nn

from harvest.engine.batchnorm import recalibrate_batchnorm


class TwoBranch(nn.Module):
    """A stem every forward pass uses and a branch only training reaches (like YOLO26's one-to-many head)."""

    def __init__(self):
        super().__init__()
        self.stem = nn.Sequential(nn.Conv2d(3, 4, 3, padding=1), nn.BatchNorm2d(4, momentum=0.03))
        self.train_only = nn.Sequential(nn.Conv2d(4, 4, 1), nn.BatchNorm2d(4))

    def forward(self, x):
        y = self.stem(x)
        return y + self.train_only(y) if self.training else y


def test_statistics_are_the_population_average_of_the_current_weights():
    torch.manual_seed(0)
    model = TwoBranch()
    images = torch.rand(12, 3, 8, 8) * 3 + 1
    batches = [(images[:6],), (images[6:],)]
    assert recalibrate_batchnorm(model, batches, torch.device("cpu"), 12) == 12
    features = model.stem[0](images).detach()
    bn = model.stem[1]
    # the average of the two batches' means and unbiased variances (momentum None: a cumulative average)
    means = torch.stack([features[:6].mean((0, 2, 3)), features[6:].mean((0, 2, 3))])
    variances = torch.stack([features[:6].var((0, 2, 3)), features[6:].var((0, 2, 3))])
    torch.testing.assert_close(bn.running_mean, means.mean(0))
    torch.testing.assert_close(bn.running_var, variances.mean(0))
    assert bn.momentum == 0.03 and model.training  # momentum and mode restored


def test_a_layer_the_evaluation_pass_does_not_reach_keeps_its_statistics():
    torch.manual_seed(0)
    model = TwoBranch()
    model.train()
    for _ in range(3):  # give both layers trained (non-default) running statistics
        model(torch.rand(4, 3, 8, 8) * 2)
    before = {k: v.clone() for k, v in model.train_only[1].state_dict().items()}
    assert not torch.allclose(before["running_mean"], torch.zeros(4))
    recalibrate_batchnorm(model, [(torch.rand(4, 3, 8, 8),)], torch.device("cpu"), 4)
    for key, value in model.train_only[1].state_dict().items():
        assert torch.equal(value, before[key]), key
    assert model.training  # the caller's mode


def test_no_images_changes_nothing():
    model = TwoBranch()
    model.train()
    model(torch.rand(4, 3, 8, 8) * 2)
    before = {k: v.clone() for k, v in model.state_dict().items()}
    assert recalibrate_batchnorm(model, [], torch.device("cpu"), 16) == 0
    for key, value in model.state_dict().items():
        assert torch.equal(value, before[key]), key
