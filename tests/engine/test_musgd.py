"""MuSGD: its Muon part against torch.optim.Muon, its SGD part against torch.optim.SGD, conv filters,
parameter groups and exact continuation from a saved state."""

import copy

import pytest
import torch
from torch import nn

from harvest.engine.musgd import MuSGD, muon_param_groups, orthogonalise


def _grads(shape, n=3, seed=0):
    g = torch.Generator().manual_seed(seed)
    return [torch.randn(shape, generator=g) for _ in range(n)]


def _run(optimizer, param, grads):
    for grad in grads:
        param.grad = grad.clone()
        optimizer.step()
    return param.detach().clone()


def test_muon_part_matches_torch_muon_on_a_matrix():
    torch.manual_seed(0)
    start = torch.randn(24, 40)
    grads = _grads((24, 40))
    ours = nn.Parameter(start.clone())
    ref = nn.Parameter(start.clone())
    got = _run(MuSGD([{"params": [ours], "use_muon": True}], lr=0.05, momentum=0.9, muon_scale=1.0,
                     sgd_scale=0.0), ours, grads)
    want = _run(torch.optim.Muon([ref], lr=0.05, weight_decay=0.0, momentum=0.9, nesterov=True), ref, grads)
    torch.testing.assert_close(got, want, atol=1e-6, rtol=0)
    # a tall matrix too (the shape scaling sqrt(rows / cols) applies)
    start, grads = torch.randn(50, 10), _grads((50, 10), seed=1)
    ours, ref = nn.Parameter(start.clone()), nn.Parameter(start.clone())
    got = _run(MuSGD([{"params": [ours], "use_muon": True}], lr=0.05, muon_scale=1.0, sgd_scale=0.0), ours, grads)
    want = _run(torch.optim.Muon([ref], lr=0.05, weight_decay=0.0, momentum=0.9), ref, grads)
    torch.testing.assert_close(got, want, atol=1e-6, rtol=0)


def test_sgd_part_matches_torch_sgd():
    start, grads = torch.randn(7), _grads((7,))
    ours, ref = nn.Parameter(start.clone()), nn.Parameter(start.clone())
    got = _run(MuSGD([ours], lr=0.1, momentum=0.9, weight_decay=0.01), ours, grads)
    want = _run(torch.optim.SGD([ref], lr=0.1, momentum=0.9, weight_decay=0.01, nesterov=True), ref, grads)
    torch.testing.assert_close(got, want, atol=0, rtol=0)


def test_muon_group_gets_both_updates():
    """One step from zero buffers on a Muon group: Δ = −lr·muon_scale·orth((1−m²)·g)·s − lr·sgd_scale·(1 + m)·g
    (first Nesterov steps: Muon's EMA look-ahead is (1 − m)·g + m·(1 − m)·g, SGD's g + m·g)."""
    start = torch.randn(8, 4, 3, 3)
    grad = torch.randn(8, 4, 3, 3)
    p = nn.Parameter(start.clone())
    p.grad = grad.clone()
    MuSGD([{"params": [p], "use_muon": True}], lr=0.01, momentum=0.9, muon_scale=0.2, sgd_scale=1.0).step()
    m = 0.9
    muon = orthogonalise((grad * (1 - m) * (1 + m)).reshape(8, -1)).float().view_as(grad)
    want = start - 0.01 * 0.2 * muon - 0.01 * (1 + m) * grad
    torch.testing.assert_close(p.detach(), want, atol=1e-6, rtol=0)


def test_orthogonalise_gives_singular_values_near_one():
    torch.manual_seed(0)
    for shape in ((16, 36), (36, 16), (8, 8)):
        x = torch.randn(shape) @ torch.diag(torch.logspace(0, 1, shape[1]))  # a 10x spread of scales
        s = torch.linalg.svdvals(orthogonalise(x).float())
        assert float(s.min()) > 0.5 and float(s.max()) < 1.3, (shape, s)
        # same singular vectors: orth(x) ≈ U·Vᵀ of x
        u, _, vh = torch.linalg.svd(x, full_matrices=False)
        assert float(torch.nn.functional.cosine_similarity((u @ vh).flatten(), orthogonalise(x).float().flatten(),
                                                           dim=0)) > 0.95


def test_muon_refuses_vectors():
    with pytest.raises(ValueError, match="2-D"):
        MuSGD([{"params": [nn.Parameter(torch.zeros(3))], "use_muon": True}])


def test_param_groups_split_like_yolo26():
    model = nn.Sequential(nn.Conv2d(3, 8, 3), nn.BatchNorm2d(8), nn.Linear(8, 2))
    groups = muon_param_groups(model, weight_decay=5e-4, boosted=("2.",), boost=3.0, lr=0.01)
    by = {(g["use_muon"], g["weight_decay"], g["lr"]): sorted(tuple(p.shape) for p in g["params"]) for g in groups}
    assert by == {(True, 5e-4, 0.01): [(8, 3, 3, 3)], (False, 0.0, 0.01): [(8,), (8,), (8,)],
                  (True, 5e-4, 0.03): [(2, 8)], (False, 0.0, 0.03): [(2,)]}


def test_state_dict_continues_exactly():
    torch.manual_seed(0)
    model = nn.Sequential(nn.Conv2d(2, 4, 3), nn.BatchNorm2d(4), nn.Flatten(), nn.Linear(4 * 16, 3))
    x = torch.randn(5, 2, 6, 6)

    def steps(net, opt, n):
        for _ in range(n):
            opt.zero_grad()
            net(x).square().mean().backward()
            opt.step()

    opt = MuSGD(muon_param_groups(model, 1e-3), lr=0.01)
    steps(model, opt, 2)
    saved_model, saved_opt = copy.deepcopy(model.state_dict()), copy.deepcopy(opt.state_dict())
    assert any("muon_buffer" in s for s in saved_opt["state"].values())
    steps(model, opt, 2)
    twin = nn.Sequential(nn.Conv2d(2, 4, 3), nn.BatchNorm2d(4), nn.Flatten(), nn.Linear(4 * 16, 3))
    twin.load_state_dict(saved_model)
    twin_opt = MuSGD(muon_param_groups(twin, 1e-3), lr=0.01)
    twin_opt.load_state_dict(saved_opt)
    steps(twin, twin_opt, 2)
    for a, b in zip(model.state_dict().values(), twin.state_dict().values()):
        assert torch.equal(a, b)


def test_musgd_trains_a_small_conv_net():
    """A learning check: on a tiny conv net fitting a fixed random target, MuSGD (momentum 0.9, lr 0.05)
    lowers the loss below 0.6 of its start in 60 steps and below Nesterov SGD at the same LR
    (measured: 1.062 → 0.528 vs SGD 0.611)."""
    def fit(make_optimizer):
        torch.manual_seed(0)
        net = nn.Sequential(nn.Conv2d(3, 16, 3, padding=1), nn.BatchNorm2d(16), nn.SiLU(),
                            nn.Conv2d(16, 4, 3, padding=1))
        x, y = torch.randn(8, 3, 8, 8), torch.randn(8, 4, 8, 8)
        opt = make_optimizer(net)
        losses = []
        for _ in range(60):
            opt.zero_grad()
            loss = (net(x) - y).square().mean()
            loss.backward()
            opt.step()
            losses.append(float(loss.detach()))
        return losses

    musgd = fit(lambda net: MuSGD(muon_param_groups(net, 5e-4, lr=0.05), lr=0.05, momentum=0.9))
    sgd = fit(lambda net: torch.optim.SGD(net.parameters(), lr=0.05, momentum=0.9, nesterov=True))
    assert musgd[0] == sgd[0]
    assert musgd[-1] < 0.6 * musgd[0] and musgd[-1] < sgd[-1], (musgd[0], musgd[-1], sgd[-1])
