from __future__ import annotations

import pytest
import torch
import torch.nn.functional as F

from egonemo.model.bev import BEVGrid, bilinear_sample, receptive_field

GRID = BEVGrid()


def test_grid_derives_100_cells_and_centres() -> None:
    assert GRID.num_cells == 100
    c = GRID.cell_centres()
    assert c[0].item() == pytest.approx(-9.9)
    assert c[-1].item() == pytest.approx(9.9)
    xy = GRID.centres_xy()
    assert xy.shape == (100, 100, 2)
    # [iy, ix]: rows are y, columns are x.
    assert xy[3, 7].tolist() == pytest.approx([-10 + 7.5 * 0.2, -10 + 3.5 * 0.2])


@pytest.mark.parametrize("extent, cell", [(20.0, 0.3), (0.0, 0.2), (0.2, 0.2)])
def test_grid_rejects_inconsistent_sizes(extent: float, cell: float) -> None:
    with pytest.raises(ValueError, match="multiple"):
        BEVGrid(extent, cell)


@pytest.mark.parametrize(
    "xy, expected",
    [
        ((-10.0, -10.0), (0, 0, True)),
        ((9.999, 0.0), (99, 50, True)),
        ((0.1, -0.1), (50, 49, True)),
        ((10.0, 0.0), (100, 50, False)),  # half-open: +10 is outside
        ((-10.001, 0.0), (-1, 50, False)),
    ],
    ids=["corner", "right-edge", "centre", "past-edge", "before-edge"],
)
def test_cell_index(xy: tuple[float, float], expected: tuple[int, int, bool]) -> None:
    ix, iy, inside = GRID.cell_index(torch.tensor([xy]))
    assert (ix.item(), iy.item(), bool(inside.item())) == expected
    assert bool(GRID.contains(torch.tensor([xy])).item()) == expected[2]


def test_bilinear_reads_a_linear_map_exactly() -> None:
    # Channel 0 holds x and channel 1 holds y at every cell centre: bilinear interpolation of
    # a linear function is exact, so any query between the outermost centres returns (x, y).
    c = -10.0 + (torch.arange(100, dtype=torch.float64) + 0.5) * 0.2  # by hand, float64
    yy, xx = torch.meshgrid(c, c, indexing="ij")
    bev = torch.stack([xx, yy])[None]  # (1, 2, H, W)
    gen = torch.Generator().manual_seed(1)
    xy = (torch.rand(1, 500, 2, generator=gen, dtype=torch.float64) * 2 - 1) * 9.9
    out = bilinear_sample(bev, xy, GRID)  # (1, 500, 2)
    torch.testing.assert_close(out, xy, rtol=0, atol=1e-9)
    # Beyond the outermost centres the border value is held.
    edge = bilinear_sample(bev, torch.tensor([[[-9.95, 12.0]]], dtype=torch.float64), GRID)
    assert edge[0, 0].tolist() == pytest.approx([-9.9, 9.9])


def test_bilinear_matches_grid_sample() -> None:
    gen = torch.Generator().manual_seed(2)
    bev = torch.randn(2, 5, 100, 100, generator=gen, dtype=torch.float64)
    xy = (torch.rand(2, 300, 2, generator=gen, dtype=torch.float64) * 2 - 1) * 11.0
    ours = bilinear_sample(bev, xy, GRID)  # (B, M, C)
    ref = F.grid_sample(
        bev,
        GRID.xy_to_normalized(xy)[:, :, None, :],  # (B, M, 1, 2)
        mode="bilinear",
        padding_mode="border",
        align_corners=False,
    )  # (B, C, M, 1)
    torch.testing.assert_close(ours, ref[..., 0].transpose(1, 2), rtol=0, atol=1e-12)


def test_bilinear_is_differentiable_in_features() -> None:
    bev = torch.zeros(1, 1, 100, 100, requires_grad=True)
    # The centre of cell (ix=50, iy=49) and a quarter cell to +x: weights 0.75 / 0.25.
    xy = torch.tensor([[[0.1 + 0.05, -0.1]]])
    bilinear_sample(bev, xy, GRID).sum().backward()  # type: ignore[no-untyped-call]
    grad = bev.grad[0, 0]  # type: ignore[index]
    assert grad[49, 50].item() == pytest.approx(0.75, abs=1e-5)
    assert grad[49, 51].item() == pytest.approx(0.25, abs=1e-5)
    assert grad.sum().item() == pytest.approx(1.0, abs=1e-6)


def test_receptive_field_of_a_conv_chain() -> None:
    assert receptive_field([]) == 1
    assert receptive_field([(3, 1), (3, 1)]) == 5
    assert receptive_field([(3, 2), (3, 1)]) == 7  # the second conv steps 2 input cells


def test_zero_padding_matches_grid_sample() -> None:
    """``padding="zeros"``: the paper's zero-padded features outside the crop."""
    gen = torch.Generator().manual_seed(3)
    bev = torch.randn(2, 5, 100, 100, generator=gen, dtype=torch.float64)
    xy = (torch.rand(2, 300, 2, generator=gen, dtype=torch.float64) * 2 - 1) * 11.0
    xy[0, :3] = torch.tensor([[0.0, 30.0], [-10.05, 0.0], [10.2, 10.2]], dtype=torch.float64)
    ours = bilinear_sample(bev, xy, GRID, padding="zeros")
    ref = F.grid_sample(
        bev,
        GRID.xy_to_normalized(xy)[:, :, None, :],
        mode="bilinear",
        padding_mode="zeros",
        align_corners=False,
    )
    torch.testing.assert_close(ours, ref[..., 0].transpose(1, 2), rtol=0, atol=1e-12)
    # Far outside: nothing; half a cell beyond the outer centre (on the edge): half of it.
    assert ours[0, 0].abs().max() == 0 and ours[0, 2].abs().max() == 0
    edge = torch.tensor([[[-10.0, 0.1]]], dtype=torch.float64)
    half = bilinear_sample(bev[:1], edge, GRID, "zeros")
    torch.testing.assert_close(half[0, 0], 0.5 * bev[0, :, 50, 0], rtol=0, atol=1e-12)
