"""The paper's FC-DenseNet: its size, a forward and backward pass at 128^2, the reduced configuration."""

import pytest
import torch

from repro.learned.model import PAPER, REDUCED, FCDenseNet, n_parameters


def test_parameter_counts():
    assert n_parameters(FCDenseNet(PAPER)) == 12_702_628  # the paper's appendix configuration
    assert 0.7e6 < n_parameters(FCDenseNet(REDUCED)) < 0.9e6


def test_full_network_forward_and_backward_at_128():
    torch.manual_seed(0)
    model = FCDenseNet(PAPER)
    x = torch.randn(2, 4, 128, 128)
    y = model(x)
    assert y.shape == (2, 4, 128, 128) and torch.isfinite(y).all()
    y.square().mean().backward()
    grads = [p.grad for p in model.parameters()]
    assert all(g is not None and torch.isfinite(g).all() for g in grads)
    assert model.first.weight.grad.abs().sum() > 0


def test_reduced_network_learns_a_fixed_batch():
    """A mapping the skip connections can carry (half the first input channel) is learnt fast."""
    torch.manual_seed(1)
    model = FCDenseNet(REDUCED)
    x = torch.randn(4, 4, 64, 64)
    target = x[:, :1].repeat(1, 4, 1, 1) * 0.5
    opt = torch.optim.Adam(model.parameters(), lr=3e-3)
    losses = []
    for _ in range(25):
        opt.zero_grad()
        loss = (model(x) - target).square().mean()
        loss.backward()
        opt.step()
        losses.append(loss.item())
    assert sum(losses[-5:]) / 5 < 0.3 * losses[0]


def test_input_size_must_suit_six_poolings():
    with pytest.raises(ValueError, match="multiples of 64"):
        FCDenseNet(REDUCED)(torch.randn(1, 4, 100, 128))
