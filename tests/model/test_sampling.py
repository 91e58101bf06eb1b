from __future__ import annotations

import torch

from egonemo.model.sampling import grid_sampling_mask

# Scan 0: three samples in cell (0, 0), two in cell (2, 0) (0.2 m cells), one padding slot.
# Scan 1: one sample, then padding.
XY = torch.tensor(
    [
        [[0.01, 0.02], [0.15, 0.1], [0.19, 0.19], [0.45, 0.05], [0.5, 0.1], [9.0, 9.0]],
        [[-3.0, 1.0], [0.0, 0.0], [0.0, 0.0], [0.0, 0.0], [0.0, 0.0], [0.0, 0.0]],
    ]
)
MASK = torch.tensor([[True] * 5 + [False], [True] + [False] * 5])


def test_one_sample_per_occupied_cell() -> None:
    for seed in range(20):
        keep = grid_sampling_mask(XY, MASK, 0.2, torch.Generator().manual_seed(seed))
        assert not (keep & ~MASK).any()
        assert keep[0, :3].sum() == 1 and keep[0, 3:5].sum() == 1
        assert keep[1].tolist() == [True] + [False] * 5


def test_choice_is_uniform_within_a_cell_and_reproducible() -> None:
    counts = torch.zeros(3)
    for seed in range(600):
        counts += grid_sampling_mask(XY, MASK, 0.2, torch.Generator().manual_seed(seed))[0, :3]
    assert ((counts / 600 - 1 / 3).abs() < 0.07).all()  # ±4σ of a binomial(600, 1/3)
    a = grid_sampling_mask(XY, MASK, 0.2, torch.Generator().manual_seed(7))
    b = grid_sampling_mask(XY, MASK, 0.2, torch.Generator().manual_seed(7))
    assert torch.equal(a, b)


def test_empty_inputs() -> None:
    mask = torch.zeros(2, 3, dtype=torch.bool)
    assert not grid_sampling_mask(torch.zeros(2, 3, 2), mask, 0.2).any()
    assert grid_sampling_mask(
        torch.zeros(2, 0, 2), torch.zeros(2, 0, dtype=torch.bool), 0.2
    ).shape == (2, 0)


def test_cells_are_the_bev_cells_about_the_sensor() -> None:
    # 0.2 m cells: [0, 0.2) and [-0.2, 0) in x are different cells, whatever the seed.
    xy = torch.tensor([[[0.01, 0.05], [0.19, 0.15], [-0.01, 0.05], [-0.19, 0.15]]])
    mask = torch.ones(1, 4, dtype=torch.bool)
    for seed in range(10):
        keep = grid_sampling_mask(xy, mask, 0.2, torch.Generator().manual_seed(seed))[0]
        assert keep[:2].sum() == 1 and keep[2:].sum() == 1


def test_keys_group_like_the_three_columns() -> None:
    # The packed int64 key must give the same (scan, cx, cy) groups as a unique over the three
    # columns, for positions far apart and scans that share cells: the same draws then keep
    # the same samples.
    gen = torch.Generator().manual_seed(3)
    xy = torch.cat([torch.rand(3, 400, 2, generator=gen) * 4 - 2, torch.full((3, 5, 2), -900.0)], 1)
    mask = torch.rand(3, 405, generator=gen) < 0.8
    keep = grid_sampling_mask(xy, mask, 0.2, torch.Generator().manual_seed(11))
    cell = torch.floor(xy / 0.2).long()
    scan = torch.arange(3)[:, None].expand(3, 405)
    keys = torch.stack([scan, cell[..., 0], cell[..., 1]], dim=-1)[mask]
    _, group = torch.unique(keys, dim=0, return_inverse=True)
    rand = torch.rand(
        keys.shape[0], generator=torch.Generator().manual_seed(11), dtype=torch.float64
    )
    best = torch.full((int(group.max()) + 1,), 2.0, dtype=torch.float64)
    best = best.scatter_reduce(0, group, rand, "amin")
    expected = torch.zeros_like(mask)
    expected[mask] = rand == best[group]
    assert torch.equal(keep, expected)
    assert int(keep.sum()) == int(group.max()) + 1
