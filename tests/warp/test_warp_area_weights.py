"""Observed points weighted by the surface they stand for (warp/fit_density.py)."""

import numpy as np
import pytest
import torch
import trimesh

from warp.errors import WarpError
from warp.fit import FitConfig, _full_cost, _init_params, _setup, _start_rotations, fit_shape
from warp.fit_density import area_weights
from warp.fit_views import render_partial_cloud


def _grid(spacing: float, x0: float, n: int) -> np.ndarray:
    u = np.arange(n) * spacing
    x, y = np.meshgrid(u + x0, u)
    return np.stack([x.ravel(), y.ravel(), np.zeros(x.size)], 1)


def test_sparser_points_stand_for_more_surface():
    dense = _grid(0.002, 0.0, 20)  # 4 cm square, 2 mm apart
    sparse = _grid(0.004, 0.1, 10)  # 4 cm square, 4 mm apart, 6 cm away
    w = area_weights(np.concatenate([dense, sparse]))
    assert w.dtype == np.float32 and w.shape == (500,)
    assert abs(float(w.mean()) - 1.0) < 1e-5
    ratio = np.median(w[400:]) / np.median(w[:400])
    assert 3.0 < ratio < 5.0  # twice the spacing: four times the area


def test_weights_are_clipped_against_the_median():
    pts = np.concatenate([_grid(0.002, 0.0, 20), [[1.0, 1.0, 1.0]]])  # one far outlier
    w = area_weights(pts, k=3, clip=4.0)
    assert w[-1] / np.median(w) <= 4.0 + 1e-4


def test_grazing_sides_of_a_cylinder_weigh_more():
    """A camera's points crowd where the surface faces it; the sides seen edge on get
    the larger weights."""
    body = trimesh.creation.cylinder(radius=0.03, height=0.2, sections=64)
    cam = np.array([0.6, 0.0, 0.0])
    pts = render_partial_cloud(body, cam, np.zeros(3), n_points=2000, noise=0.0, seed=0)
    w = area_weights(pts)
    side = np.abs(pts[:, 1]) / 0.03  # 0 facing the camera, 1 at the silhouette
    assert np.median(w[side > 0.9]) > 2.0 * np.median(w[side < 0.5])


@pytest.mark.parametrize(("k", "clip", "match"), [(0, 10.0, "k >= 1"), (6, 0.5, "clip")])
def test_bad_arguments(k, clip, match):
    with pytest.raises(WarpError, match=match):
        area_weights(np.zeros((10, 3)), k=k, clip=clip)


def test_fewer_than_two_points_weigh_one():
    assert area_weights(np.zeros((1, 3))).tolist() == [1.0]
    assert area_weights(np.zeros((5, 3))).tolist() == [1.0] * 5  # all duplicates


def test_round_models_weigh_their_points_and_report_the_even_cost(small_mug_model, posed_view):
    """`area_weighting=None` follows the model's metadata["round"]; the search ranks by
    the weighted cost, while the cost a fit reports leaves the weights out."""
    import dataclasses

    from warp.model import load_model
    from warp.procedural import make_mesh

    _, _, cam, pts = posed_view(make_mesh("bottle", seed=5), camera=(0.5, 0.1, 0.3))
    bottle = load_model("bottle")
    cfg = FitConfig(up=(0, 0, 1), camera=cam)
    prob = _setup(bottle, pts, cfg)[0]
    assert prob.obs_w is not None and prob.obs_w.shape == (len(pts),)
    assert _setup(small_mug_model, pts, cfg)[0].obs_w is None
    assert _setup(bottle, pts, dataclasses.replace(cfg, area_weighting=False))[0].obs_w is None
    assert (
        _setup(small_mug_model, pts, dataclasses.replace(cfg, area_weighting=True))[0].obs_w
        is not None
    )
    gen = torch.Generator().manual_seed(0)
    R0 = _start_rotations(cfg, True, prob.R_up.double().numpy(), False, gen, True)
    p = _init_params(prob, R0, cfg, True, None)
    weighted = _full_cost(prob, p, cfg, False)
    even = _full_cost(prob, p, cfg, False, weighted=False)
    assert not torch.allclose(weighted, even)
    prob.obs_w = None
    assert torch.allclose(_full_cost(prob, p, cfg, False), even)


@pytest.mark.slow
def test_weighted_bottle_fit_keeps_its_width(posed_view):
    """A bottle seen from one side: the weighted fit (the default for round models) keeps
    the seen width within a few millimetres and reports the unweighted cost."""
    from warp.model import load_model
    from warp.procedural import make_mesh

    model = load_model("bottle")
    bottle = make_mesh("bottle", seed=5)
    _, _, cam, pts = posed_view(bottle, camera=(0.5, 0.1, 0.3))
    fit = fit_shape(model, pts, FitConfig(up=(0, 0, 1), camera=cam, seed=0))
    width = float(np.ptp(fit.points_object[:, 0]))
    assert abs(width - float(bottle.extents[0])) < 0.006
    warm = fit_shape(
        model, pts, FitConfig(up=(0, 0, 1), camera=cam, seed=0, init=fit, area_weighting=False)
    )
    assert warm.cost <= fit.cost * 1.0001  # the same even cost, from where the fit ended
