"""Joint shape + pose fit of a category model to an observed cloud (paper §4.1, Alg. 2).

Parameters per restart: latent v (D,), per-axis scale s (3,), translation t (3,) and a
rotation — a 2x3 matrix through Gram-Schmidt in SE(3) mode, or yaw about the known up
vector plus a small tilt in upright mode. Many restarts are optimised together as one
batch with Adam on a one-sided Chamfer (observed -> model) + a size prior.

`preset="paper"` reproduces the reference: lr 1e-2, 100 steps, 1000 canonical points
drawn with replacement per step, size prior 1e-2, anisotropic scale, final cost on all
points, 180 random SE(3) starts (15 batches of 12) or 12 yaws when upright.
`preset="default"` is ours: a deterministic spread of starts pruned by successive
halving, coarse-to-fine point samples, early stopping, a weak latent prior, and the
visibility-aware free-space cost when the camera centre is known (fit_visibility.py).
Hand-written on torch (not scipy.optimize) because all restarts share one batched
nearest-neighbour + Adam step.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np
import torch

from warp.errors import WarpError
from warp.geometry import (
    align_z_to,
    axis_angle_to_matrix,
    gram_schmidt,
    random_rotations,
    rot_z,
    sample_surface,
    spread_rotations,
)
from warp.results import ShapeFit

if TYPE_CHECKING:
    # warp.model calls into this module (`CategoryModel.fit`); the fit needs the model's
    # type only
    from warp.fit_visibility import FreeSpaces
    from warp.model import CategoryModel

PRESETS = ("default", "paper")


@dataclass(frozen=True)
class FitConfig:
    """How to fit. `up` (world up vector) implies the upright prior; `upright=True` without
    `up` takes +Z of the cloud frame as up. `camera` (camera centre in the cloud frame, or
    several with `camera_index`) enables the visibility-aware cost (default preset).
    `init` warm-starts from a previous fit (tracking). `fixed_scale` freezes the per-axis
    scale."""

    preset: str = "default"
    upright: bool = False
    up: tuple[float, float, float] | np.ndarray | None = None
    camera: tuple[float, float, float] | np.ndarray | None = None
    init: ShapeFit | None = None
    fixed_scale: tuple[float, float, float] | np.ndarray | None = None
    # Several cameras: `camera` holds their centres (K, 3) and `camera_index` (N,) says
    # which of them saw each point; each camera's points carve their own free space
    # (a fused cloud has no single viewpoint that explains every point).
    camera_index: np.ndarray | None = None
    # one scale for x and y (solids of revolution): None takes the model's
    # metadata["round"]. Free, a single view stretches the seen width and shrinks the
    # unseen depth (bottles 8-9.5 cm across fitted 5.5-6.5 cm deep)
    round_xy: bool | None = None
    device: str = "cpu"
    seed: int = 0
    max_tilt_deg: float = 8.0  # upright prior: tilt beyond this is penalised
    visibility_weight: float = 1.0
    # Two-sided visibility term (with a camera): model points the camera would see (a
    # z-buffer of the model's own points) pay their squared distance to the nearest
    # observed point, at this weight; 0 = off (measured in benchmarks/README.md, shape
    # accuracy).
    two_sided_weight: float = 0.0
    # Default preset: weight each observed point by the surface it stands for
    # (warp/fit_density.py), so grazing sides count as much as the side facing the
    # camera; None takes the model's metadata["round"] (solids of revolution, whose radius
    # the grazing sides set; mugs fit worse with it: benchmarks/README.md, shape
    # accuracy). `ShapeFit.cost` stays unweighted, comparable across models.
    area_weighting: bool | None = None
    latent_prior: float = 1e-6  # default preset: m^2 per unit of (v / sigma)^2
    max_points: int = 3000  # observed points kept (seeded subsample) in the default preset
    # Default preset: False stops before the final fine stage. For comparing several
    # models on one cloud (labelling): rank the coarse fits by cost, then warm-start
    # (`init=`) only the winner, instead of polishing every candidate.
    polish: bool = True
    # Default preset, models that are not round: carry more restarts to the fine stages,
    # which a mug's handle yaw needs (see `_fit_default`); False keeps the cheaper search
    # (the geometric detector's labelling fits, which must stay within the frame budget).
    wide_search: bool = True
    # Refits from other restarts (search seeds seed + 1000 i, same observed points) while
    # the fit's confidence is under `retry_below`, and keeps the lowest cost: a single
    # view now and then leaves every restart in one shrunken or turned local minimum
    # (physics benchmark, arbitrary mugs: 8 of 100 fits under 0.5, none placed; trees:
    # a branch fitted at 0.35 with a cost 9x the 0.84 refit's). 0 = one fit.
    retries: int = 0
    retry_below: float = 0.5
    # Default preset: scales the search's Adam steps and points per step (not its
    # restarts): under 1 trades accuracy for speed (Chamfer against seconds in
    # benchmarks/README.md, fit speed).
    effort: float = 1.0


@dataclass
class _Params:
    v: torch.Tensor  # (B,D)
    s: torch.Tensor  # (B,3)
    t: torch.Tensor  # (B,3)
    r6: torch.Tensor | None  # (B,2,3) SE(3) mode
    yaw: torch.Tensor | None  # (B,) upright mode
    tilt: torch.Tensor | None  # (B,2) upright mode

    def select(self, idx: torch.Tensor) -> _Params:
        def f(x: torch.Tensor) -> torch.Tensor:
            return x.detach()[idx].clone()

        def g(x: torch.Tensor | None) -> torch.Tensor | None:
            return None if x is None else f(x)

        return _Params(f(self.v), f(self.s), f(self.t), g(self.r6), g(self.yaw), g(self.tilt))

    def upright(self) -> tuple[torch.Tensor, torch.Tensor]:
        """(yaw, tilt) of an upright-mode restart."""
        if self.yaw is None or self.tilt is None:
            raise ValueError("not an upright-mode restart (no yaw or tilt)")
        return self.yaw, self.tilt

    def leaves(self, fixed_scale: bool, free_tilt: bool) -> list[torch.Tensor]:
        out = [self.v, self.t]
        if not fixed_scale:
            out.append(self.s)
        if self.r6 is not None:
            out.append(self.r6)
        else:
            yaw, tilt = self.upright()
            out.append(yaw)
            if free_tilt:
                out.append(tilt)
        for x in out:
            x.requires_grad_(True)
        return out


class _Problem:
    """Tensors shared by every restart: model, observed cloud, priors."""

    def __init__(self, model: CategoryModel, obs: np.ndarray, cfg: FitConfig, R_up):
        dev = torch.device(cfg.device)
        self.dev = dev
        self.canon = torch.as_tensor(model.canonical_points, device=dev) + torch.as_tensor(
            model.pca_mean, device=dev
        ).reshape(-1, 3)
        self.comps = torch.as_tensor(model.pca_components, device=dev).reshape(
            model.n_components, -1, 3
        )
        var = torch.as_tensor(model.pca_variances, device=dev)
        # Components with (numerically) no variance are frozen at zero.
        self.mask = (var > var.max() * 1e-6).float()
        # canonical points and components as one (1 + D, N, 3) basis: a sample's warped
        # points are one gather and one matrix product with (1, v * mask)
        self.basis = torch.cat([self.canon[None], self.comps], 0)
        self.sigma = var.clamp_min(float(var.max()) * 1e-6 + 1e-20).sqrt()
        self.obs = torch.as_tensor(obs, dtype=torch.float32, device=dev)
        self.R_up: torch.Tensor | None = (
            None if R_up is None else torch.as_tensor(R_up, dtype=torch.float32, device=dev)
        )
        self.n = self.canon.shape[0]
        self.D = self.comps.shape[0]
        self.free: FreeSpaces | None = None
        # (M,) weights of the observed points in the search's Chamfer, None = even
        self.obs_w: torch.Tensor | None = None
        self.fixed_scale: torch.Tensor | None = None
        self.round_xy = bool(
            model.metadata.get("round", False) if cfg.round_xy is None else cfg.round_xy
        )
        if cfg.fixed_scale is not None:
            self.fixed_scale = torch.as_tensor(
                np.asarray(cfg.fixed_scale, dtype=np.float32).reshape(3), device=dev
            )

    def rotations(self, p: _Params) -> torch.Tensor:
        if p.r6 is not None:
            return gram_schmidt(p.r6)
        yaw, tilt = p.upright()
        tilt3 = torch.cat([tilt, torch.zeros_like(tilt[:, :1])], dim=1)
        return self.up_rotation() @ axis_angle_to_matrix(tilt3) @ rot_z(yaw)

    def up_rotation(self) -> torch.Tensor:
        """R_up of an upright fit (its z axis is the up direction)."""
        if self.R_up is None:
            raise ValueError("an upright fit needs an up rotation")
        return self.R_up

    def object_points(self, p: _Params, idx: torch.Tensor | None) -> torch.Tensor:
        """(B,K,3) scaled object-frame points for canonical indices `idx` (None = all)."""
        basis = self.basis if idx is None else self.basis.index_select(1, idx)
        coef = torch.cat([torch.ones_like(p.v[:, :1]), p.v * self.mask], 1)  # (B, 1 + D)
        shape = (coef @ basis.reshape(basis.shape[0], -1)).reshape(p.v.shape[0], -1, 3)
        return shape * self.scales(p)[:, None, :]

    def scales(self, p: _Params) -> torch.Tensor:
        """(B,3) per-axis scales in use (fixed, or x = y for round models)."""
        if self.fixed_scale is not None:
            return self.fixed_scale[None].expand(p.s.shape[0], 3)
        if self.round_xy:
            return torch.cat([p.s[:, :1], p.s[:, :1], p.s[:, 2:]], dim=1)
        return p.s

    def world_points(self, p: _Params, idx: torch.Tensor | None):
        obj = self.object_points(p, idx)
        R = self.rotations(p)
        return obj, obj @ R.transpose(1, 2) + p.t[:, None, :]


def _nn_sqdist(obs: torch.Tensor, pts: torch.Tensor) -> torch.Tensor:
    """(M,3) observed, (B,K,3) model -> (B,M) squared distance to the nearest model point.

    The nearest indices are found without autograd; the gradient then flows through the
    gathered nearest points only (the same gradient as the dense matrix's, a fraction of
    the memory). On the CPU, past about 10^5 pairs per restart, one scipy KD-tree per
    restart finds them 2-14x faster than the dense (B,M,K) matrix and its argmin
    (benchmarks/README.md, fit speed); small problems and other devices take the matrix."""
    with torch.no_grad():
        if pts.device.type == "cpu" and pts.shape[1] * obs.shape[0] >= 100_000:
            from scipy.spatial import cKDTree

            o = obs.detach().numpy()
            # One worker: for a few thousand queries, starting threads costs more than the
            # query (2-4x slower with two on two cores). Unbalanced trees with 32-point
            # leaves build and query about 1.4x faster here (same nearest points).
            j = torch.as_tensor(
                np.stack(
                    [
                        cKDTree(b, leafsize=32, balanced_tree=False).query(o)[1]
                        for b in pts.detach().numpy()
                    ]
                )
            )
        else:
            d2 = torch.baddbmm(
                (pts * pts).sum(-1)[:, None, :],
                obs[None].expand(pts.shape[0], -1, -1),
                pts.transpose(1, 2),
                alpha=-2.0,
            )
            j = d2.argmin(-1)  # (B,M)
    near = torch.gather(pts, 1, j[..., None].expand(-1, -1, 3))
    return ((near - obs[None]) ** 2).sum(-1)


def _nn_obs_sqdist(pts: torch.Tensor, obs: torch.Tensor) -> torch.Tensor:
    """(B,K,3) model, (M,3) observed -> (B,K) squared distance to the nearest observed
    point (one KD-tree on the observed points, found without autograd)."""
    with torch.no_grad():
        from scipy.spatial import cKDTree

        flat = pts.detach().reshape(-1, 3).cpu().numpy()
        j = torch.as_tensor(cKDTree(obs.detach().cpu().numpy()).query(flat)[1], device=pts.device)
    return ((pts - obs[j].reshape(pts.shape)) ** 2).sum(-1)


def _objective(
    prob: _Problem, p: _Params, idx, obs, cfg: FitConfig, paper: bool, obs_w=None
) -> torch.Tensor:
    """(B,) cost of each restart on model sample `idx` and observed sample `obs`, whose
    Chamfer terms `obs_w` (M,) weighs (None = evenly)."""
    obj, pts = prob.world_points(p, idx)
    if paper:
        chamfer = _nn_sqdist(obs, pts).clamp_min(0).sqrt().mean(1)
        prior = 1e-2 * (obj * obj).sum(-1).max(1).values
        return chamfer + prior
    d2 = _nn_sqdist(obs, pts)
    near_obs = d2.mean(1) if obs_w is None else (d2 * obs_w).sum(1) / obs_w.sum()
    cost = near_obs + 1e-2 * 1e-2 * (obj * obj).sum(-1).max(1).values
    if prob.free is not None:
        pen = prob.free.penalty(pts)
        cost = cost + cfg.visibility_weight * (pen * pen).mean(1)
        if cfg.two_sided_weight > 0:
            seen = prob.free.visible(pts).to(pts.dtype)
            near = _nn_obs_sqdist(pts, obs)
            cost = cost + cfg.two_sided_weight * (near * seen).sum(1) / seen.sum(1).clamp_min(1)
    if cfg.latent_prior > 0 and prob.D:
        cost = cost + cfg.latent_prior * ((p.v * prob.mask / prob.sigma) ** 2).mean(1)
    if p.tilt is not None:
        lim = math.radians(cfg.max_tilt_deg)
        over = torch.relu(p.tilt.norm(dim=1) - lim)
        cost = cost + 1e-3 * over * over + 1e-6 * (p.tilt * p.tilt).sum(1)
    return cost


def _run_adam(
    prob, p, cfg, steps, n_model, n_obs, lr, gen, paper, free_tilt, patience=0, prune=None
) -> _Params:
    """Optimise all restarts in `p` together and return them. `prune` = (after, keep):
    after that many steps only the `keep` restarts of lowest `_rank_cost` go on, with
    their Adam moments (the same optimisation, on fewer restarts)."""
    params = p.leaves(cfg.fixed_scale is not None, free_tilt)
    # fused: one kernel for every parameter (the per-tensor loop cost ~2 ms a step on CPU)
    opt = torch.optim.Adam(params, lr=lr, fused=True)
    best, stall = math.inf, 0
    for step in range(steps):
        if prune is not None and step == prune[0] and p.v.shape[0] > prune[1]:
            for x in params:
                x.requires_grad_(False)
            order = torch.argsort(_rank_cost(prob, p, cfg, gen))[: prune[1]]
            p = p.select(order)
            kept = p.leaves(cfg.fixed_scale is not None, free_tilt)
            opt = _select_adam(opt, params, kept, order, lr)
            params, best, stall = kept, math.inf, 0
        idx = torch.randint(0, prob.n, (n_model,), generator=gen).to(prob.dev)
        obs, w = _obs_sample(prob, n_obs, gen)
        opt.zero_grad(set_to_none=True)
        loss = _objective(prob, p, idx, obs, cfg, paper, w)
        loss.sum().backward()
        opt.step()
        if patience:
            cur = float(loss.detach().min())
            if cur < best * (1 - 1e-3):
                best, stall = cur, 0
            else:
                stall += 1
                if stall >= patience:
                    break
    for x in params:
        x.requires_grad_(False)
    return p


def _select_adam(opt, old: list[torch.Tensor], new: list[torch.Tensor], rows, lr: float):
    """A fused Adam over `new`, the `rows` of the restarts in `old`, that goes on from
    `opt`'s moments and step count for those rows."""
    out = torch.optim.Adam(new, lr=lr, fused=True)
    for a, b in zip(old, new, strict=True):
        st = opt.state.get(a)
        if st:
            out.state[b] = {
                "step": st["step"].clone(),
                "exp_avg": st["exp_avg"][rows].clone(),
                "exp_avg_sq": st["exp_avg_sq"][rows].clone(),
            }
    return out


def _rank_cost(prob: _Problem, p: _Params, cfg: FitConfig, gen, points: int = 0) -> torch.Tensor:
    """(B,) objective on `points` canonical and as many observed points (0: `_RANK_POINTS`
    and all observed points): how restarts are ranked between and within stages."""
    points = 0 if points >= _RANK_POINTS else points
    n = min(prob.n, points or _RANK_POINTS)
    with torch.no_grad():
        idx = torch.randint(0, prob.n, (n,), generator=gen).to(prob.dev)
        obs, w = _obs_sample(prob, points or None, gen)
        return _objective(prob, p, idx, obs, cfg, False, w)


def _obs_sample(prob: _Problem, n: int | None, gen) -> tuple[torch.Tensor, torch.Tensor | None]:
    """`n` observed points drawn without replacement and their weights (all of them when
    `n` is None or not fewer than the cloud)."""
    obs, w = prob.obs, prob.obs_w
    if n is not None and n < obs.shape[0]:
        sel = torch.randperm(obs.shape[0], generator=gen)[:n].to(prob.dev)
        obs = obs.index_select(0, sel)
        w = None if w is None else w.index_select(0, sel)
    return obs, w


def _full_cost(
    prob: _Problem, p: _Params, cfg: FitConfig, paper: bool, weighted: bool = True
) -> torch.Tensor:
    """(B,) objective with every canonical point (final ranking), chunked over restarts;
    `weighted=False` leaves the observed points' weights out (the reported cost)."""
    out = []
    w = prob.obs_w if weighted else None
    with torch.no_grad():
        for b in range(p.v.shape[0]):
            sub = p.select(torch.tensor([b], device=prob.dev))
            out.append(_objective(prob, sub, None, prob.obs, cfg, paper, w))
    return torch.cat(out)


def _init_params(
    prob: _Problem, R0: torch.Tensor, cfg: FitConfig, upright: bool, init_fit
) -> _Params:
    """Restarts from rotations R0 (B,3,3): translation puts the model centroid on the
    observed centroid; scale 1; latent 0 (or the warm-start values)."""
    b = R0.shape[0]
    dev = prob.dev
    v = torch.zeros(b, prob.D, device=dev)
    s = torch.ones(b, 3, device=dev)
    if init_fit is not None:
        v[:] = torch.as_tensor(np.asarray(init_fit.latent, dtype=np.float32), device=dev)
        s[:] = torch.as_tensor(np.asarray(init_fit.scale, dtype=np.float32), device=dev)
    if prob.fixed_scale is not None:
        s[:] = prob.fixed_scale
    tmp = _Params(v, s, torch.zeros(b, 3, device=dev), None, None, None)
    centroid = prob.object_points(tmp, None).mean(1)  # (B,3)
    if upright:
        # R0 = R_up @ Rtilt @ Rz(yaw): recover yaw and tilt.
        Rl = prob.up_rotation().T[None] @ R0
        zp = Rl[:, :, 2]
        ez = torch.tensor([0.0, 0.0, 1.0], device=dev).expand_as(zp)
        axis = torch.linalg.cross(ez, zp, dim=-1)
        sn = axis.norm(dim=-1, keepdim=True)
        ang = torch.atan2(sn, (zp * ez).sum(-1, keepdim=True))
        tilt3 = torch.where(sn > 1e-9, axis / sn.clamp_min(1e-12) * ang, torch.zeros_like(axis))
        Rz = axis_angle_to_matrix(tilt3).transpose(1, 2) @ Rl
        yaw = torch.atan2(Rz[:, 1, 0], Rz[:, 0, 0])
        p = _Params(v, s, torch.zeros(b, 3, device=dev), None, yaw, tilt3[:, :2].clone())
    else:
        p = _Params(v, s, torch.zeros(b, 3, device=dev), R0[:, :2, :].clone(), None, None)
    R = prob.rotations(p)
    if init_fit is not None:
        p.t[:] = torch.as_tensor(np.asarray(init_fit.T_world_object)[:3, 3], dtype=torch.float32)
    else:
        p.t[:] = prob.obs.mean(0)[None] - (R @ centroid[:, :, None])[:, :, 0]
    return p


def _radial_direction(xy: np.ndarray) -> np.ndarray | None:
    """Unit (2,) direction of what sticks out of a round body seen along its axis (a mug's
    handle), from points `xy` (N, 2) projected on the plane across the axis; None when
    too little sticks out or it points several ways.

    A circle fitted to the points (algebraic least squares, refitted twice on the points
    within 1.15x the median radius, so the handle does not pull it) gives the body; the
    points beyond 1.25x its radius are the handle, and their mean bearing its direction.
    A partial view shows an arc of the body, enough to place the circle."""
    xy = np.asarray(xy, dtype=np.float64)
    keep = np.ones(len(xy), dtype=bool)
    r, med, sol = np.zeros(len(xy)), 0.0, np.zeros(3)  # set by the first pass below
    for _ in range(3):
        if keep.sum() < 10:
            return None
        a = np.c_[2.0 * xy[keep], np.ones(int(keep.sum()))]
        sol = np.linalg.lstsq(a, (xy[keep] ** 2).sum(1), rcond=None)[0]
        r = np.linalg.norm(xy - sol[:2], axis=1)
        med = float(np.median(r[keep]))
        keep = r < 1.15 * med
    out = r > 1.25 * med
    if out.sum() < max(10, 0.015 * len(xy)):
        return None
    u = (xy[out] - sol[:2]) / r[out, None]
    m = u.mean(0)
    n = float(np.linalg.norm(m))
    return m / n if n >= 0.7 else None


def _model_bearing(points: np.ndarray) -> np.ndarray | None:
    """Unit (2,) bearing of a handle on a whole upright shape's round body, in its object
    frame: the mean offset of the outermost 3 % of the points from the axis through the
    centre of the lowest 3 % (the foot, which no handle reaches down to). None unless
    those points reach 1.4-3x the median radius, all one way (mean unit bearing >= 0.9):
    the shipped and ShapeNet mugs give 1.7-1.8x and 0.99; bowls, bottles, cups and boxes
    reach under 1.3x, trees and racks 4-10x. A circle fit, as for a partial view, would
    be pulled by the inner wall and floor a whole model has."""
    P = np.asarray(points, dtype=np.float64)
    foot = P[P[:, 2] <= P[:, 2].min() + 0.03 * np.ptp(P[:, 2])]
    off = P[:, :2] - 0.5 * (foot[:, :2].min(0) + foot[:, :2].max(0))
    r = np.linalg.norm(off, axis=1)
    far = r >= np.percentile(r, 97)
    reach = float(np.percentile(r, 97) / max(float(np.median(r)), 1e-12))
    if not (1.4 <= reach <= 3.0) or float(r[far].min()) <= 0.0:
        return None
    if float(np.linalg.norm((off[far] / r[far, None]).mean(0))) < 0.9:
        return None
    d = off[far].mean(0)
    return d / float(np.linalg.norm(d))


def _cloud_turn(prob: _Problem, R: np.ndarray, t: np.ndarray) -> float | None:
    """Turn (radians) about the object's z that points the model's handle at the observed
    cloud's, for the object frame (R, t): the bearing of what sticks out of the round body
    in the observed points minus that of the model's mean shape; None if the cloud shows
    none or the model has no handle on a round body (`_model_bearing`)."""
    obj = (prob.obs.cpu().numpy().astype(np.float64) - t) @ R
    seen = _radial_direction(obj[:, :2])
    own = _model_bearing(prob.canon.cpu().numpy())
    if seen is None or own is None:
        return None
    return math.atan2(seen[1], seen[0]) - math.atan2(own[1], own[0])


# Default preset, upright: yaw starts for models that are not round (a mug's handle),
# and for round ones (solids of revolution: their yaw matters only for the details
# that are not round, benchmarks/README.md, shape accuracy).
_UPRIGHT_YAWS = 16
_ROUND_YAWS = 4
# Default preset, SE(3): up directions (Fibonacci sphere) and yaws about each; round
# models need fewer yaws (their yaw is free but for the details that are not round),
# a mug's handle all six (benchmarks/README.md, fit speed).
_SE3_DIRS = 12
_SE3_YAWS = 6
_SE3_ROUND_YAWS = 2


def _start_rotations(
    cfg: FitConfig, upright: bool, R_up, paper: bool, gen, round_xy: bool = False
) -> torch.Tensor:
    if cfg.init is not None:
        return torch.as_tensor(
            np.asarray(cfg.init.T_world_object)[None, :3, :3], dtype=torch.float32
        )
    if upright:
        n = 12 if paper else (_ROUND_YAWS if round_xy else _UPRIGHT_YAWS)
        yaws = torch.arange(n, dtype=torch.float64) * (2 * math.pi / n)
        return (torch.as_tensor(R_up)[None] @ rot_z(yaws)).float()
    if paper:
        return random_rotations(180, gen).float()
    return torch.as_tensor(
        spread_rotations(_SE3_DIRS, _SE3_ROUND_YAWS if round_xy else _SE3_YAWS), dtype=torch.float32
    )


def _validate_points(points) -> np.ndarray:
    try:
        pts = np.asarray(points, dtype=np.float64)
    except (TypeError, ValueError):
        raise WarpError("observed cloud is not a numeric array") from None
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise WarpError(f"observed cloud must be (N,3), got shape {pts.shape}")
    if len(pts) == 0:
        raise WarpError("observed cloud is empty")
    if not np.isfinite(pts).all():
        raise WarpError(
            f"observed cloud has {int((~np.isfinite(pts)).any(1).sum())} points with NaN/inf"
        )
    if len(pts) < 10:
        raise WarpError(f"observed cloud has only {len(pts)} points (need >= 10)")
    return pts


def fit_shape(
    model: CategoryModel, points: np.ndarray, config: FitConfig = FitConfig()
) -> ShapeFit:
    """Fit `model` (shape latent, per-axis scale, pose) to an observed (N,3) cloud.

    Returns a ShapeFit whose `T_world_object` maps the canonical frame (after scaling) into
    the cloud's frame. Same input and seed give the same output.
    """
    t0 = time.perf_counter()
    cfg = config
    if cfg.retries < 0:
        raise WarpError(f"retries must be >= 0, got {cfg.retries}")
    if not (math.isfinite(cfg.two_sided_weight) and cfg.two_sided_weight >= 0):
        raise WarpError(f"two_sided_weight must be >= 0, got {cfg.two_sided_weight}")
    if not (math.isfinite(cfg.effort) and cfg.effort > 0):
        raise WarpError(f"effort must be a positive number, got {cfg.effort}")
    prob, cfg_i, origin, upright, R_up = _setup(model, points, cfg)
    best = _search(model, prob, cfg_i, origin, upright, R_up, int(cfg.seed))
    for i in range(1, cfg.retries + 1):
        if not best.confidence < cfg.retry_below:  # also stops on a NaN confidence
            break
        again = _search(model, prob, cfg_i, origin, upright, R_up, int(cfg.seed) + 1000 * i)
        if again.cost < best.cost:
            best = again
    return replace(best, seconds=time.perf_counter() - t0)


def _setup(model: CategoryModel, points: np.ndarray, cfg: FitConfig):
    """Checks and the problem shared by every search of one fit: the observed subsample
    (seeded by `cfg.seed`), centred on its centroid, the up rotation, the warm start in
    the centred frame and the free space seen by the camera."""
    if cfg.preset not in PRESETS:
        raise WarpError(f"unknown fit preset {cfg.preset!r} (choose {' or '.join(PRESETS)})")
    paper = cfg.preset == "paper"
    pts = _validate_points(points)
    cams, seen_by = (None, None) if paper else _cameras(cfg, len(pts))
    rng = np.random.default_rng(cfg.seed)
    if not paper and len(pts) > cfg.max_points:
        keep = np.sort(rng.choice(len(pts), cfg.max_points, replace=False))
        pts = pts[keep]
        seen_by = None if seen_by is None else seen_by[keep]
    # Work relative to the cloud centroid (float32 accuracy far from the origin).
    origin = pts.mean(0)
    obs = (pts - origin).astype(np.float32)
    upright = cfg.upright or cfg.up is not None
    R_up = None
    if upright:
        try:
            R_up = align_z_to(
                np.asarray(cfg.up if cfg.up is not None else (0, 0, 1), dtype=np.float64)
            )
        except ValueError as exc:
            raise WarpError(f"bad up vector: {exc}") from None
    init = cfg.init
    if init is not None:
        T = np.array(init.T_world_object, dtype=np.float64)
        T[:3, 3] -= origin
        init = replace(init, T_world_object=T)
        if np.asarray(init.latent).shape != (model.n_components,):
            raise WarpError(
                f"warm start has a {np.asarray(init.latent).shape} latent, model has {model.n_components}"
            )
    prob = _Problem(model, obs, cfg, R_up)
    weigh = cfg.area_weighting
    if weigh is None:
        weigh = bool(model.metadata.get("round", False))
    if weigh and not paper:
        from warp.fit_density import area_weights

        prob.obs_w = torch.as_tensor(area_weights(obs), device=prob.dev)
    if cams is not None and seen_by is not None:
        from warp.fit_visibility import FreeSpaces, build_free_space

        # A camera that saw a sliver (under 10 points or 5 % of the cloud: the object at
        # its image's edge, or mostly hidden) draws no trustworthy silhouette.
        least = max(10, int(np.ceil(0.05 * len(obs))))
        spaces = [
            build_free_space(obs[seen_by == k], cams[k] - origin, device=cfg.device)
            for k in range(len(cams))
            if (seen_by == k).sum() >= least
        ]
        prob.free = FreeSpaces(tuple(spaces)) if spaces else None
    return prob, replace(cfg, init=init), origin, upright, R_up


def _cameras(cfg: FitConfig, n: int) -> tuple[np.ndarray | None, np.ndarray | None]:
    """Camera centres (K, 3) and which camera saw each of the `n` points, checked."""
    if cfg.camera is None:
        if cfg.camera_index is not None:
            raise WarpError("camera_index given without camera centres")
        return None, None
    try:
        cams = np.asarray(cfg.camera, dtype=np.float64)
    except (TypeError, ValueError):
        raise WarpError(f"camera centre must be 3 finite numbers, got {cfg.camera!r}") from None
    if cams.shape == (3,):
        cams = cams[None]
    if cams.ndim != 2 or cams.shape[1] != 3 or len(cams) == 0 or not np.isfinite(cams).all():
        raise WarpError(
            f"camera centre must be 3 finite numbers or (K, 3) of them, got {cfg.camera!r}"
        )
    if cfg.camera_index is None:
        if len(cams) > 1:
            raise WarpError(f"{len(cams)} cameras need camera_index: which one saw each point")
        return cams, np.zeros(n, dtype=np.int64)
    idx = np.asarray(cfg.camera_index)
    if idx.shape != (n,) or not np.issubdtype(idx.dtype, np.integer):
        raise WarpError(f"camera_index must be {n} integers (one per point), got shape {idx.shape}")
    if idx.min() < 0 or idx.max() >= len(cams):
        raise WarpError(f"camera_index must be in [0, {len(cams)}), got {idx.min()}..{idx.max()}")
    return cams, idx.astype(np.int64)


def _search(model, prob, cfg, origin, upright, R_up, search_seed: int) -> ShapeFit:
    """One search over restarts seeded by `search_seed` (`cfg` holds the centred warm start)."""
    t0 = time.perf_counter()
    paper = cfg.preset == "paper"
    gen = torch.Generator().manual_seed(search_seed)
    R0 = _start_rotations(cfg, upright, R_up, paper, gen, prob.round_xy).to(prob.dev)
    if paper:
        p = _fit_paper(prob, R0, cfg, upright, gen)
    else:
        p = _fit_default(prob, R0, cfg, upright, gen)
    return _result(model, prob, p, cfg, paper, origin, time.perf_counter() - t0)


def _fit_paper(prob, R0, cfg, upright, gen) -> _Params:
    """Reference schedule: batches of 12 restarts, 100 Adam steps each, best final cost."""
    best_cost, best = math.inf, None
    for i in range(0, R0.shape[0], 12):
        p = _init_params(prob, R0[i : i + 12], cfg, upright, cfg.init)
        p = _run_adam(prob, p, cfg, 100, 1000, None, 1e-2, gen, True, free_tilt=False)
        c = _full_cost(prob, p, cfg, True)
        j = int(torch.argmin(c))
        if float(c[j]) < best_cost:
            best_cost, best = float(c[j]), p.select(torch.tensor([j], device=prob.dev))
    if best is None:
        raise WarpError("no restart of the fit reached a finite cost")
    return best


@dataclass(frozen=True)
class _Stage:
    """One stage of the default search: Adam `steps` on `n_model` canonical and `n_obs`
    observed points drawn each step, then the `keep` lowest-cost restarts go on;
    `patience` > 0 stops the stage after that many steps without a 0.1 % gain;
    `prune_after` > 0 goes on with the `keep` best restarts alone after that many steps."""

    steps: int
    n_model: int
    n_obs: int
    keep: int
    lr: float
    patience: int = 0
    prune_after: int = 0

    def prune(self) -> tuple[int, int] | None:
        return (self.prune_after, self.keep) if self.prune_after else None


# Stage tables of the default preset (measured in benchmarks/warp_bench.py; profile and
# trade-off in benchmarks/README.md, fit speed).
_WARM = (_Stage(40, 1000, 1000, 1, 5e-3, 10),)
# The last stage runs all its steps on 1500 canonical points: stopped early (on the
# noise of point subsamples) or on sparser model samples (whose nearest-neighbour cost
# rewards a shrunken shape), fits ended short of the lowest cost a warm start from the
# true shape reaches (shape accuracy in benchmarks/README.md).
_UPRIGHT_FINE = _Stage(40, 1500, 1000, 1, 5e-3, prune_after=15)
_SE3_FINE = _Stage(40, 1500, 1000, 1, 3e-3, prune_after=15)
# Round models, or the cheaper search (labelling): few yaws need a full polish.
_UPRIGHT_NARROW = (
    _Stage(20, 200, 200, 4, 2e-2),
    _Stage(25, 500, 500, 1, 1e-2, 10),
    _UPRIGHT_FINE,
)
# An asymmetric shape's yaw (a mug's handle) rests on a few per cent of the points, so
# the best yaw after the coarse steps is often not the best polished one: several yaws
# go on to the fine stage.
_UPRIGHT_WIDE = (
    _Stage(20, 200, 200, 10, 2e-2),
    _Stage(25, 500, 500, 4, 1e-2),
    _UPRIGHT_FINE,
)
# Upright, when the cloud shows which way its handle points (`_cloud_turn`): that yaw
# alone is fitted. With a sweep of yaws beside it and the lowest cost choosing, a
# barely seen handle was lost now and then (benchmarks/README.md, fit speed).
_UPRIGHT_CUED = (
    _Stage(20, 150, 150, 1, 2e-2),
    _Stage(20, 300, 300, 1, 1e-2),
    _UPRIGHT_FINE,
)
_SE3_NARROW = (
    _Stage(20, 150, 150, 16, 2e-2),
    _Stage(20, 300, 300, 4, 1e-2),
    _Stage(25, 500, 500, 1, 5e-3, 10),
    _SE3_FINE,
)
# the same for SE(3) starts: a mug's handle or axis direction needs more of them polished
_SE3_WIDE = (
    _Stage(20, 150, 150, 24, 2e-2),
    _Stage(20, 300, 300, 8, 1e-2),
    _Stage(25, 500, 500, 3, 5e-3),
    _SE3_FINE,
)
# Restarts are ranked between stages on `_RANK_POINTS` canonical and all observed
# points, or, in a polished narrow search (round models), on this many times the
# stage's points per step: as good a ranking of round shapes, for a fraction of the
# nearest neighbours. A mug's handle, a few per cent of the points, needs the full
# sample (benchmarks/README.md, fit speed), and so do the labelling fits
# (`polish=False`), whose costs compare models.
_RANK_SCALE = 4
_RANK_POINTS = 2000


def _schedule(cfg: FitConfig, upright: bool, wide: bool) -> tuple[_Stage, ...]:
    if cfg.init is not None:
        return _WARM
    stages: tuple[_Stage, ...]
    if upright:
        stages = _UPRIGHT_WIDE if wide else _UPRIGHT_NARROW
    else:
        stages = _SE3_WIDE if wide else _SE3_NARROW
    return stages if cfg.polish else stages[:-1]


def _scaled(st: _Stage, effort: float) -> _Stage:
    """`st` with its steps and points per step scaled by `effort` (restarts kept)."""
    n = lambda x, least: max(least, round(x * effort))  # noqa: E731
    return replace(
        st,
        steps=n(st.steps, 3),
        n_model=n(st.n_model, 50),
        n_obs=n(st.n_obs, 50),
        prune_after=n(st.prune_after, 1) if st.prune_after else 0,
    )


def _fit_default(prob, R0, cfg, upright, gen) -> _Params:
    """Successive halving over restarts with coarse-to-fine samples; early stop at the end."""
    # round (yaw-symmetric) models and coarse fits, which only rank models, search narrow
    wide = cfg.wide_search and cfg.polish and not prob.round_xy
    stages = _schedule(cfg, upright, wide)
    if upright and wide and cfg.init is None:
        turn = _cloud_turn(prob, prob.R_up.double().cpu().numpy(), np.zeros(3))
        if turn is not None:
            cue = prob.R_up @ rot_z(torch.tensor(turn, dtype=torch.float32, device=prob.dev))
            R0, stages = cue[None], _UPRIGHT_CUED
    p = _init_params(prob, R0, cfg, upright, cfg.init)
    start = p.select(torch.arange(p.v.shape[0], device=prob.dev)) if cfg.init is not None else None
    if cfg.effort != 1.0:
        stages = tuple(_scaled(st, cfg.effort) for st in stages)
    # an asymmetric model's SE(3) search also tries the best restart's turns about its own
    # up axis (`_turned`) and its upside-down pose (`_flipped`) in the last stage
    turns = wide and not upright and cfg.init is None
    for i, st in enumerate(stages):
        if turns and i == len(stages) - 1:
            q = _turned(prob, p)  # p is in rank order: restart 0 is the best
            p = _cat(p, *(x for x in (q, _flipped(prob, p)) if x is not None))
        p = _run_adam(
            prob,
            p,
            cfg,
            st.steps,
            st.n_model,
            st.n_obs,
            st.lr,
            gen,
            False,
            free_tilt=True,
            patience=st.patience,
            prune=st.prune(),
        )
        if p.v.shape[0] > st.keep:
            pts = _RANK_SCALE * st.n_model if cfg.polish and not wide else 0
            p = p.select(torch.argsort(_rank_cost(prob, p, cfg, gen, pts))[: st.keep])
    if p.v.shape[0] > 1:
        c = _full_cost(prob, p, cfg, False)
        p = p.select(torch.argsort(c)[:1])
    # a warm start never ends worse than it began (Adam on point subsamples can drift a
    # converged fit up by a few per cent of its full cost)
    if start is not None and float(_full_cost(prob, start, cfg, False)[0]) < float(
        _full_cost(prob, p, cfg, False)[0]
    ):
        p = start
    return p


def _turned(prob: _Problem, p: _Params) -> _Params | None:
    """Turns of restart 0 of `p` about its own up axis (object z, through the model's
    centroid): the one that points the model's handle where the cloud's sticks out
    (`_cloud_turn`; None when they already agree within 20 degrees), or, if the cloud
    shows none, 90, 180 and 270 degrees.

    A mug seen from an arbitrary side is a near-solid of revolution plus a handle on a
    few per cent of the points: the SE(3) search can settle with the body right and the
    handle turned away from where it is seen (physics benchmark, seed 3: 4 of 100
    arbitrary mugs with their handle in view fitted 110-175 deg off, confidence
    0.69-0.79). Turning about the body's axis is the one move that keeps the body and
    tries the handle elsewhere."""
    with torch.no_grad():
        R = prob.rotations(p)[0]
        turn = _cloud_turn(prob, R.double().cpu().numpy(), p.t[0].double().cpu().numpy())
        if turn is None:
            angles = torch.arange(1, 4, device=prob.dev) * (math.pi / 2)
        else:
            turn = math.remainder(turn, 2 * math.pi)
            if abs(turn) < math.radians(20.0):
                return None
            angles = torch.tensor([turn], device=prob.dev)
        return _rotated(prob, p, R @ rot_z(angles))


def _flipped(prob: _Problem, p: _Params) -> _Params:
    """Restart 0 of `p` upside down: a half-turn about the horizontal axis through the
    model's centroid along its handle's bearing (`_model_bearing`; object x without
    one), so the body's up points the other way and the handle stays where it was.

    A mug seen from an arbitrary side shows a short open cylinder whose two ends look
    alike from many views, so the SE(3) search can settle upside down, which no turn
    about the up axis undoes (benchmarks/README.md, flip candidate). Its own turns are
    not added: they changed no fit there."""
    with torch.no_grad():
        R = prob.rotations(p)[0]
        own = _model_bearing(prob.canon.cpu().numpy())
        ax = (1.0, 0.0) if own is None else (float(own[0]), float(own[1]))
        half = torch.tensor([[ax[0] * math.pi, ax[1] * math.pi, 0.0]], device=prob.dev)
        return _rotated(prob, p, R @ axis_angle_to_matrix(half))


def _rotated(prob: _Problem, p: _Params, Rs: torch.Tensor) -> _Params:
    """Copies of restart 0 of `p` with the rotations `Rs` (k,3,3), each moved so that the
    model's centroid stays where it was."""
    with torch.no_grad():
        R = prob.rotations(p)[0]
        c = prob.object_points(p, None)[0].mean(0)
        q = p.select(torch.zeros(Rs.shape[0], dtype=torch.long, device=prob.dev))
        q.r6 = Rs[:, :2, :].clone()
        q.t = p.t[:1].expand(Rs.shape[0], 3) + (R @ c)[None] - Rs @ c
    return q


def _cat(*ps: _Params) -> _Params:
    """The restarts of each of `ps`, in order."""

    def f(xs: list[torch.Tensor | None]) -> torch.Tensor | None:
        if any(x is None for x in xs):
            return None
        return torch.cat([x.detach() for x in xs if x is not None])

    return _Params(
        torch.cat([q.v for q in ps]).detach(),
        torch.cat([q.s for q in ps]).detach(),
        torch.cat([q.t for q in ps]).detach(),
        f([q.r6 for q in ps]),
        f([q.yaw for q in ps]),
        f([q.tilt for q in ps]),
    )


def _result(model, prob, p, cfg, paper, origin, seconds) -> ShapeFit:
    from scipy.spatial import cKDTree

    with torch.no_grad():
        cost = float(_full_cost(prob, p, cfg, paper, weighted=False)[0])
        obj, world = prob.world_points(p, None)
        R = prob.rotations(p)[0].double().cpu().numpy()
        s = prob.scales(p)[0].cpu().numpy()
    obj = obj[0].cpu().numpy().astype(np.float32)
    world = world[0].cpu().numpy().astype(np.float64) + origin
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = p.t[0].double().cpu().numpy() + origin
    d = cKDTree(world).query(prob.obs.cpu().numpy() + origin)[0]
    diag = float(np.linalg.norm(obj.max(0) - obj.min(0)))
    tol = max(0.004, 0.03 * diag)
    residual = float(np.median(d))
    inliers = float((d < tol).mean())
    # Shapes far from the category's sizes (a mug squashed flat to explain a plate) are
    # implausible however well they match: scale factors far from 1 (beyond ~2x, which real
    # objects of one category do span) cut the confidence.
    plausible = math.exp(-float(np.sum(np.log(np.maximum(s, 1e-6)) ** 2)) / (2 * 0.7**2))
    confidence = float(np.clip(inliers * math.exp(-((residual / tol) ** 2)) * plausible, 0.0, 1.0))
    return ShapeFit(
        category=model.category,
        latent=p.v[0].cpu().numpy().astype(np.float32),
        scale=np.asarray(s, dtype=np.float32),
        T_world_object=T,
        cost=cost,
        confidence=confidence,
        points=world.astype(np.float32),
        points_object=obj,
        n_vertices=model.n_vertices,
        faces=model.faces,
        residual=residual,
        inlier_fraction=inliers,
        seconds=seconds,
    )


def completed_surface(fit: ShapeFit, n_points: int = 20000, seed: int = 0) -> np.ndarray:
    """(n_points, 3) float32 even samples of the fitted mesh's surface, world frame.

    `fit.points` keeps the canonical points in correspondence (what interaction warping
    transfers), so its density follows the canonical mesh's vertices; this is the
    completed shape at a fixed density, for measuring or exporting the surface."""
    if n_points < 1:
        raise WarpError(f"n_points must be >= 1, got {n_points}")
    return sample_surface(fit.mesh("world"), n_points, seed).astype(np.float32)
