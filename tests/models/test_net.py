"""TBSRecon matches §5.2: parameter count, shapes, any T (fully convolutional)."""

from __future__ import annotations

import pytest

torch = pytest.importorskip("torch")

from models.net import NetConfig, TBSRecon, param_count  # noqa: E402

pytestmark = pytest.mark.torch


def test_param_count_matches_the_spec() -> None:
    assert param_count(TBSRecon(NetConfig(c_in=1740, c_static=243))) == 3_645_178


@pytest.mark.parametrize("T", [1, 8, 21])
def test_shapes(T: int) -> None:
    net = TBSRecon().eval()
    out = net(torch.randn(3, 1740, T), torch.randn(3, 243))
    assert out.shape == (3, 90, T)


def test_static_input_is_broadcast_over_time() -> None:
    net = TBSRecon().eval()
    with torch.no_grad():
        out = net(torch.zeros(1, 1740, 40), torch.randn(1, 243))  # constant input over time
    # receptive field 17 (§5.3): frames at least 8 from either end never see the zero padding
    torch.testing.assert_close(out[..., 8:32], out[..., 8:9].expand(-1, -1, 24))
