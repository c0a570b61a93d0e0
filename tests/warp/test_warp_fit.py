"""Fitting shape and pose to partial views of procedural mugs."""

import math
from dataclasses import replace

import numpy as np
import pytest

from warp.errors import WarpError
from warp.fit import FitConfig, fit_shape
from warp.geometry import axis_angle_error
from warp.learn import chamfer, sample_surface


def _errors(fit, posed, T):
    up_err = np.degrees(axis_angle_error(fit.T_world_object[:3, :3], T[:3, :3]))
    cd = chamfer(fit.points, sample_surface(posed, 20000, 2))
    return up_err, cd


@pytest.mark.slow
def test_mug_seen_from_one_side_upright_with_camera(small_mug_model, mug_meshes, posed_view):
    posed, T, cam, pts = posed_view(mug_meshes[4], yaw=0.7)
    fit = fit_shape(small_mug_model, pts, FitConfig(up=(0, 0, 1), camera=cam, seed=0))
    up_err, cd = _errors(fit, posed, T)
    assert up_err < 10.0
    assert cd < 0.006  # two-sided Chamfer, completed cloud vs the whole true surface
    assert 0.0 < fit.confidence <= 1.0
    # A cloud that is not a mug (a flat 20 cm plate of points) gets a lower confidence
    # than the mug's cloud under the same settings (no camera: the plate has none).
    rng = np.random.default_rng(0)
    plate = np.c_[rng.uniform(-0.1, 0.1, (1500, 2)), rng.normal(0, 0.001, 1500)] + T[:3, 3]
    junk = fit_shape(small_mug_model, plate, FitConfig(up=(0, 0, 1), seed=0))
    mug = fit_shape(small_mug_model, pts, FitConfig(up=(0, 0, 1), seed=0))
    assert junk.confidence < mug.confidence
    assert fit.points.shape == (small_mug_model.n_points, 3) and fit.points.dtype == np.float32
    mesh = fit.mesh()
    assert len(mesh.vertices) == small_mug_model.n_vertices
    # Warm start from the fit stays put and is quick to converge.
    again = fit_shape(small_mug_model, pts, FitConfig(init=fit, camera=cam))
    assert np.linalg.norm(again.T_world_object[:3, 3] - fit.T_world_object[:3, 3]) < 0.01


@pytest.mark.slow
def test_mug_without_up_vector_uses_the_camera(small_mug_model, mug_meshes, posed_view):
    posed, T, cam, pts = posed_view(mug_meshes[4], yaw=2.0, seed=1)
    fit = fit_shape(small_mug_model, pts, FitConfig(camera=cam, seed=0))
    up_err, cd = _errors(fit, posed, T)
    assert up_err < 10.0 and cd < 0.008


@pytest.mark.slow
def test_paper_preset_upright(small_mug_model, mug_meshes, posed_view):
    posed, T, cam, pts = posed_view(mug_meshes[4], yaw=0.7)
    fit = fit_shape(small_mug_model, pts, FitConfig(preset="paper", upright=True))
    up_err, cd = _errors(fit, posed, T)
    assert up_err < 1e-3  # 12 yaws about +z, no tilt
    assert cd < 0.01


@pytest.mark.slow
def test_same_seed_same_fit_and_fixed_scale(small_mug_model, mug_meshes, posed_view):
    _, _, cam, pts = posed_view(mug_meshes[4])
    cfg = FitConfig(up=(0, 0, 1), fixed_scale=(1.0, 1.0, 1.0), seed=3)
    a, b = fit_shape(small_mug_model, pts, cfg), fit_shape(small_mug_model, pts, cfg)
    assert np.array_equal(a.points, b.points) and a.cost == b.cost
    assert np.allclose(a.scale, 1.0)
    # Pose and points agree: points = T @ (scale * warped canonical).
    p = a.points_object @ a.T_world_object[:3, :3].T + a.T_world_object[:3, 3]
    assert np.allclose(p, a.points, atol=1e-5)


@pytest.mark.parametrize(
    "points,match",
    [
        (np.zeros((0, 3)), "empty"),
        (np.zeros((20, 2)), r"\(N,3\)"),
        (np.full((20, 3), np.nan), "NaN"),
        (np.zeros((5, 3)), "only 5"),
    ],
)
def test_bad_clouds(small_mug_model, points, match):
    with pytest.raises(WarpError, match=match):
        fit_shape(small_mug_model, points)


def test_bad_options(small_mug_model):
    pts = np.random.default_rng(0).normal(size=(100, 3)) * 0.03
    with pytest.raises(WarpError, match="preset"):
        fit_shape(small_mug_model, pts, FitConfig(preset="fast"))
    with pytest.raises(WarpError, match="up"):
        fit_shape(small_mug_model, pts, FitConfig(up=(0, 0, 0)))
    with pytest.raises(WarpError, match="retries"):
        fit_shape(small_mug_model, pts, FitConfig(retries=-1))


@pytest.mark.parametrize(
    ("camera", "index", "match"),
    [
        (np.zeros((2, 3)), None, "2 cameras need camera_index"),
        (None, np.zeros(100, dtype=int), "without camera"),
        (np.zeros((2, 3)), np.zeros(99, dtype=int), "100 integers"),
        (np.zeros((2, 3)), np.zeros(100), "100 integers"),  # floats are not indices
        (np.zeros((2, 3)), np.full(100, 2), r"\[0, 2\)"),
        (np.zeros((2, 2)), np.zeros(100, dtype=int), r"\(K, 3\)"),
        ((0.0, np.nan, 1.0), None, "finite"),
    ],
)
def test_bad_camera_options(small_mug_model, camera, index, match):
    pts = np.random.default_rng(0).normal(size=(100, 3)) * 0.03
    with pytest.raises(WarpError, match=match):
        fit_shape(small_mug_model, pts, FitConfig(camera=camera, camera_index=index))


def test_free_space_of_several_cameras_is_the_mean_of_their_views(mug_meshes, posed_view):
    import torch

    from warp.fit_visibility import FreeSpaces, build_free_space

    cams = [(0.45, 0.15, 0.3), (-0.35, -0.25, 0.3)]
    views = [posed_view(mug_meshes[4], camera=c, seed=i) for i, c in enumerate(cams)]
    posed = views[0][0]
    spaces = [build_free_space(pts, cam) for _, _, cam, pts in views]
    both = FreeSpaces(tuple(spaces))
    surface = torch.as_tensor(sample_surface(posed, 2000, 3), dtype=torch.float32)[None]
    # the true surface blocks no camera's rays: nothing to pay, seen from either side
    assert float(both.penalty(surface).mean()) < 1e-3
    # a point between the first camera and the mug is free space for that camera only
    centre = posed.bounds.mean(0)
    front = centre + 0.08 * (np.asarray(cams[0]) - centre) / np.linalg.norm(cams[0] - centre)
    q = torch.as_tensor(front, dtype=torch.float32)[None, None]
    one, other = (float(s.penalty(q)) for s in spaces)
    assert one > 0.02
    assert float(both.penalty(q)) == pytest.approx((one + other) / 2, rel=1e-5)


@pytest.mark.slow
def test_mug_seen_by_two_cameras_uses_both_free_spaces(small_mug_model, mug_meshes, posed_view):
    cams = [(0.45, 0.15, 0.3), (-0.35, -0.25, 0.3)]
    views = [posed_view(mug_meshes[4], yaw=2.0, camera=c, seed=i) for i, c in enumerate(cams)]
    posed, T = views[0][0], views[0][1]
    pts = np.concatenate([v[3] for v in views])
    index = np.repeat([0, 1], [len(v[3]) for v in views])
    cfg = FitConfig(camera=np.array(cams), camera_index=index, seed=0)
    fit = fit_shape(small_mug_model, pts, cfg)
    up_err, cd = _errors(fit, posed, T)
    assert up_err < 10.0 and cd < 0.006
    # one camera given as a (1, 3) array with its index is the single-camera fit
    _, _, cam, one = views[0]
    a = fit_shape(small_mug_model, one, FitConfig(camera=cam, seed=0, polish=False))
    b = fit_shape(
        small_mug_model,
        one,
        FitConfig(camera=cam[None], camera_index=np.zeros(len(one), int), seed=0, polish=False),
    )
    np.testing.assert_allclose(a.points, b.points, atol=1e-6)


def test_retries_refit_unsure_fits_and_keep_the_lowest_cost(small_mug_model):
    """A cloud no mug explains (a flat plate) fits unsure: with retries the result is the
    lowest-cost of several restarts' searches, never worse than the single fit; a fit
    at or above `retry_below` is not refitted."""
    rng = np.random.default_rng(0)
    plate = np.c_[rng.uniform(-0.1, 0.1, (800, 2)), rng.normal(0, 0.001, 800)]
    base = FitConfig(up=(0, 0, 1), seed=2, polish=False)
    single = fit_shape(small_mug_model, plate, base)
    assert single.confidence < 0.5
    retried = fit_shape(small_mug_model, plate, replace(base, retries=2, retry_below=1.01))
    assert retried.cost <= single.cost
    never = fit_shape(small_mug_model, plate, replace(base, retries=2, retry_below=0.0))
    assert never.cost == single.cost and np.array_equal(never.points, single.points)
    # the retries search elsewhere: over several seeds some retried fit differs
    costs = {
        fit_shape(small_mug_model, plate, replace(base, seed=s, retries=1, retry_below=1.01)).cost
        != fit_shape(small_mug_model, plate, replace(base, seed=s)).cost
        for s in range(3)
    }
    assert True in costs


@pytest.mark.slow
def test_coarse_fit_then_warm_polish(small_mug_model, mug_meshes, posed_view):
    """polish=False (labelling) stops early; warm-starting the winner polishes it."""
    posed, T, cam, pts = posed_view(mug_meshes[4], yaw=0.7)
    cfg = FitConfig(up=(0, 0, 1), camera=cam, seed=0)
    coarse = fit_shape(small_mug_model, pts, FitConfig(up=(0, 0, 1), camera=cam, polish=False))
    polished = fit_shape(small_mug_model, pts, FitConfig(up=(0, 0, 1), camera=cam, init=coarse))
    full = fit_shape(small_mug_model, pts, cfg)
    assert polished.cost <= coarse.cost
    up_err, cd = _errors(polished, posed, T)
    assert up_err < 10.0 and cd < 0.006
    assert polished.cost < 2 * full.cost


@pytest.mark.slow
def test_round_models_fit_one_scale_for_x_and_y(posed_view):
    """The shipped bottle model is round (metadata): x and y scales stay equal, so a
    single view cannot shrink the unseen depth; `round_xy=False` frees them again."""
    from warp.model import load_model
    from warp.procedural import make_mesh

    model = load_model("bottle")
    assert model.metadata["round"] is True and load_model("mug").metadata["round"] is False
    bottle = make_mesh("bottle", seed=5)
    _, _, cam, pts = posed_view(bottle, camera=(0.5, 0.1, 0.3))
    tied = fit_shape(model, pts, FitConfig(up=(0, 0, 1), camera=cam, seed=0))
    assert tied.scale[0] == tied.scale[1]
    free = fit_shape(model, pts, FitConfig(up=(0, 0, 1), camera=cam, seed=0, round_xy=False))
    assert free.scale[0] != free.scale[1]
    width = float(np.ptp(tied.points_object[:, 0]))
    assert abs(width - float(bottle.extents[0])) < 0.01


@pytest.mark.slow
def test_turns_about_up_bring_back_a_handle_turned_away(small_mug_model, mug_meshes, posed_view):
    """The last stage of an SE(3) fit also polishes the best restart's turns about its up
    axis (`_turned`): started from the right body with the handle turned 180 degrees
    about the mug's axis, the pruned last stage comes back to the right side."""
    import torch

    from warp import fit as F
    from warp.fit_visibility import build_free_space

    def angle(Ra, Rb):  # full rotation between two frames, degrees
        c = (np.trace(np.asarray(Ra).T @ np.asarray(Rb)) - 1.0) / 2.0
        return float(np.degrees(np.arccos(np.clip(c, -1.0, 1.0))))

    posed, T, cam, pts = posed_view(mug_meshes[4], yaw=0.7)
    cfg = FitConfig(camera=cam, seed=0)
    good = fit_shape(small_mug_model, pts, cfg)
    assert angle(good.T_world_object[:3, :3], T[:3, :3]) < 15.0
    origin = pts.mean(0)
    obs = (pts - origin).astype(np.float32)
    prob = F._Problem(small_mug_model, obs, cfg, None)
    prob.free = build_free_space(obs, cam - origin)
    flip = np.diag([-1.0, -1.0, 1.0, 1.0])  # 180 deg about the object's z
    T0 = good.T_world_object @ flip
    T0[:3, 3] -= origin
    init = replace(good, T_world_object=T0)
    R0 = torch.as_tensor(T0[None, :3, :3], dtype=torch.float32)
    p = F._init_params(prob, R0, replace(cfg, init=init), False, init)
    q = F._turned(prob, p)
    assert q is not None and q.v.shape[0] in (1, 3)  # the cloud's cue, or 90/180/270
    st, gen = F._SE3_FINE, torch.Generator().manual_seed(0)
    both = F._cat(p, q)
    out = F._run_adam(
        prob, both, cfg, st.steps, st.n_model, st.n_obs, st.lr, gen, False, True, 0, st.prune()
    )
    assert out.v.shape[0] == 1
    R = prob.rotations(out)[0].double().numpy()
    assert angle(R, T[:3, :3]) < 15.0
    assert angle(T0[:3, :3], T[:3, :3]) > 150.0  # it started wrong
    if q.v.shape[0] == 1:  # the cloud showed its handle: the fit now agrees with it
        assert F._turned(prob, out) is None


def test_flipped_turns_the_best_restart_upside_down_about_its_handle(small_mug_model):
    """`_flipped`: restart 0 alone, its up axis reversed, its handle's bearing and the
    model's centroid where they were in the world."""
    import torch

    from warp import fit as F

    cfg = FitConfig(seed=0)
    obs = np.zeros((10, 3), dtype=np.float32)
    prob = F._Problem(small_mug_model, obs, cfg, None)
    gen = torch.Generator().manual_seed(0)
    R0 = F._start_rotations(cfg, False, None, False, gen)[:3]
    p = F._init_params(prob, R0, cfg, False, None)
    p.t = torch.tensor([[0.1, -0.2, 0.3], [0.0, 0.0, 0.0], [1.0, 1.0, 1.0]])
    q = F._flipped(prob, p)
    assert q.v.shape[0] == 1 and torch.equal(q.v[0], p.v[0]) and torch.equal(q.s[0], p.s[0])
    R, Rf = prob.rotations(p)[0], prob.rotations(q)[0]
    assert torch.allclose(Rf[:, 2], -R[:, 2], atol=1e-5)  # up points the other way
    own = F._model_bearing(prob.canon.numpy())
    h = torch.tensor([own[0], own[1], 0.0], dtype=torch.float32)
    assert torch.allclose(Rf @ h, R @ h, atol=1e-5)  # the handle stays on its side
    _, a = prob.world_points(p.select(torch.tensor([0])), None)
    _, b = prob.world_points(q, None)
    assert torch.allclose(a[0].mean(0), b[0].mean(0), atol=1e-5)


@pytest.mark.slow
def test_flipped_candidate_rights_an_upside_down_mug(small_mug_model, mug_meshes, posed_view):
    """The last stage of an SE(3) fit also polishes the best restart upside down
    (`_flipped`): started from the right fit turned upside down, the last stage alone
    stays upside down, and with the flipped candidate beside it comes back upright."""
    import torch

    from warp import fit as F
    from warp.fit_visibility import build_free_space

    posed, T, cam, pts = posed_view(mug_meshes[4], yaw=0.7)
    cfg = FitConfig(camera=cam, seed=0)
    good = fit_shape(small_mug_model, pts, cfg)
    up = T[:3, 2]
    assert _up_err(good.T_world_object[:3, :3], up) < 10.0
    origin = pts.mean(0)
    obs = (pts - origin).astype(np.float32)
    prob = F._Problem(small_mug_model, obs, cfg, None)
    prob.free = build_free_space(obs, cam - origin)
    down = np.diag([1.0, -1.0, -1.0, 1.0])  # 180 deg about the object's x
    T0 = good.T_world_object @ down
    T0[:3, 3] -= origin
    init = replace(good, T_world_object=T0)
    R0 = torch.as_tensor(T0[None, :3, :3], dtype=torch.float32)
    p = F._init_params(prob, R0, replace(cfg, init=init), False, init)
    assert _up_err(T0[:3, :3], up) > 170.0  # it starts upside down
    st = F._SE3_FINE

    def last_stage(q):
        gen = torch.Generator().manual_seed(0)
        out = F._run_adam(
            prob, q, cfg, st.steps, st.n_model, st.n_obs, st.lr, gen, False, True, 0, st.prune()
        )
        assert out.v.shape[0] == 1
        return prob.rotations(out)[0].double().numpy()

    assert _up_err(last_stage(p), up) > 90.0  # polishing alone does not right it
    assert _up_err(last_stage(F._cat(p, F._flipped(prob, p))), up) < 10.0


def _up_err(R, up) -> float:
    """Degrees between a frame's z axis and the true up."""
    c = float(np.dot(np.asarray(R)[:, 2], up))
    return float(np.degrees(np.arccos(np.clip(c, -1.0, 1.0))))


def test_pruned_restarts_keep_their_adam_moments():
    """`_select_adam`: the restarts that go on after a prune keep their own rows of
    Adam's moments and its step count, so their optimisation goes on unchanged."""
    import torch

    from warp import fit as F

    x = torch.arange(12.0).reshape(3, 4).requires_grad_(True)
    opt = torch.optim.Adam([x], lr=0.1, fused=True)
    for _ in range(3):
        opt.zero_grad()
        (x**2 * torch.tensor([[1.0], [2.0], [3.0]])).sum().backward()
        opt.step()
    rows = torch.tensor([2, 0])
    y = x.detach()[rows].clone().requires_grad_(True)
    new = F._select_adam(opt, [x], [y], rows, 0.1)
    old, got = opt.state[x], new.state[y]
    assert torch.equal(got["exp_avg"], old["exp_avg"][rows])
    assert torch.equal(got["exp_avg_sq"], old["exp_avg_sq"][rows])
    assert float(got["step"]) == float(old["step"]) == 3.0
    # one more step moves the kept rows as it moves them in the whole batch
    w = torch.tensor([[1.0], [2.0], [3.0]])
    whole = x.detach().clone().requires_grad_(True)
    whole_opt = F._select_adam(opt, [x], [whole], torch.arange(3), 0.1)
    for v, o, weight in ((y, new, w[rows]), (whole, whole_opt, w)):
        o.zero_grad()
        (v**2 * weight).sum().backward()
        o.step()
    assert torch.allclose(y.detach(), whole.detach()[rows])


def test_pruned_last_stage_ends_with_one_restart(small_mug_model):
    """`_run_adam(prune=(after, keep))` goes on with `keep` restarts after `after` steps."""
    import torch

    from warp import fit as F

    rng = np.random.default_rng(0)
    pts = (small_mug_model.warp_points()[rng.choice(small_mug_model.n_points, 800)]).astype(
        np.float32
    )
    obs = pts - pts.mean(0)
    cfg = FitConfig(seed=0)
    prob = F._Problem(small_mug_model, obs, cfg, None)
    gen = torch.Generator().manual_seed(0)
    R0 = F._start_rotations(cfg, False, None, False, gen)[:5]
    p = F._init_params(prob, R0, cfg, False, None)
    out = F._run_adam(prob, p, cfg, 6, 200, 200, 1e-2, gen, False, True, 0, (3, 2))
    assert out.v.shape[0] == 2 and out.r6 is not None and out.r6.shape == (2, 2, 3)
    assert bool(torch.isfinite(F._full_cost(prob, out, cfg, False)).all())


@pytest.mark.parametrize("yaw", [-0.3, -1.2, -2.0])  # handle in view of the camera
def test_radial_direction_finds_a_seen_handle(mug_meshes, posed_view, yaw):
    """The cloud's own cue for an upright fit (`warp.fit._radial_direction`): on a partial
    view of a procedural mug (handle along +x) turned by `yaw`, what sticks out of the
    round body points where the handle went; the model-side bearing
    (`_model_bearing`) of the unturned whole mug is +x."""
    from warp import fit as F

    mug = mug_meshes[4]
    _, _, _, pts = posed_view(mug, yaw=yaw, camera=(0.2, -0.45, 0.3), t=(0.0, 0.0, 0.0))
    d = F._radial_direction(pts[:, :2])
    assert d is not None
    assert abs(math.remainder(math.atan2(d[1], d[0]) - yaw, 2 * math.pi)) < math.radians(15)
    own = F._model_bearing(sample_surface(mug, 5000, 0))
    assert abs(math.atan2(own[1], own[0])) < math.radians(5)
    # shapes without one handle on a round body give no cue: a tree's branches reach
    # far and several ways, a bowl has nothing sticking out
    from warp.model import load_model

    for name in ("tree", "bowl", "box"):
        assert F._model_bearing(load_model(name).warp_points()) is None
    # a round body with nothing sticking out shows no direction
    ring = np.c_[np.cos(np.linspace(0, 3, 400)), np.sin(np.linspace(0, 3, 400))] * 0.04
    assert F._radial_direction(ring) is None


def test_round_models_start_from_fewer_yaws():
    """Upright starts: 16 yaws for shapes with a handle, 4 for solids of revolution, 12
    for the paper preset, whatever the model; SE(3): 12 up directions with 6 yaws each,
    2 for solids of revolution."""
    import torch

    from warp.fit import _start_rotations

    gen = torch.Generator().manual_seed(0)
    R_up = np.eye(3)
    assert _start_rotations(FitConfig(), True, R_up, False, gen).shape == (16, 3, 3)
    assert _start_rotations(FitConfig(), True, R_up, False, gen, round_xy=True).shape[0] == 4
    assert _start_rotations(FitConfig(), True, R_up, True, gen, round_xy=True).shape[0] == 12
    assert _start_rotations(FitConfig(), False, None, False, gen).shape == (72, 3, 3)
    assert _start_rotations(FitConfig(), False, None, False, gen, round_xy=True).shape[0] == 24
