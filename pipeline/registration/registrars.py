"""Registrars: find the rigid motion between two clouds of the same object.

Every registrar answers the same question: the world-frame motion `T` (4x4) that maps the
source cloud (frame t) onto the target cloud (frame t+1), starting from the guess `init`.
Quality is scored the same way for all of them (`score`: fitness = share of source points
with a target point within the correspondence distance, and the point-to-plane RMSE of those
inliers), so the quality gate means the same thing whichever method is chosen.

- `icp_point_to_plane`: Open3D ICP on target normals with a robust kernel (FACTS.md: ~0.1 deg,
  ~0.1 mm on 5k-point object clouds).
- `icp_point_to_point`: iteratively reweighted Kabsch on nearest neighbours, written here
  because Open3D's point-to-point estimation takes no robust kernel.
- `kiss_icp`: kiss_icp.KissICP configured for objects (deskew off, mm voxels, fixed threshold).
- `global_registration`: FPFH (Open3D) + RANSAC (numpy, seeded), for recovery only (~0.3 s a step).
"""

from __future__ import annotations

from collections.abc import Callable
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from pipeline.registration.config import GlobalRegistrationParams, TrajectoryParams


@dataclass
class Registration:
    T: np.ndarray  # (4, 4) motion mapping source points onto the target
    fitness: float  # share of source points with a target point within max correspondence
    inlier_rmse: float  # metres, over those inliers (inf when there are none)
    method: str = ""


class Registrar(Protocol):
    def __call__(self, source: np.ndarray, target: np.ndarray, init: np.ndarray) -> Registration:
        """source (N, 3), target (M, 3) world points; init (4, 4) initial motion guess."""
        ...


def open3d_single_threaded():
    """open3d, limited to one thread in this process. Open3D runs its loops on TBB, which
    OMP_NUM_THREADS doesn't reach, and its reductions (ICP's normal equations, fitness and
    RMSE) add the threads' partial sums in whatever order they finish: the same clouds gave
    poses ~1e-12 mm apart from run to run, so no two trajectory artifacts had the same bytes.
    One thread sums in one order; the executor already runs one episode per core."""
    import open3d as o3d

    if o3d.utility.get_max_threads() != 1:
        o3d.utility.set_max_threads(1)
    return o3d


def _cloud(points: np.ndarray):
    o3d = open3d_single_threaded()
    pc = o3d.geometry.PointCloud()
    pc.points = o3d.utility.Vector3dVector(np.asarray(points, dtype=np.float64))
    return pc


def rigid(T: np.ndarray) -> np.ndarray:
    """T with its rotation projected back onto SO(3): solvers return R off by ~1e-7, and
    composing hundreds of steps (or inverting by transpose) would let that grow."""
    U, _, Vt = np.linalg.svd(np.asarray(T, dtype=np.float64)[:3, :3])
    out = np.array(T, dtype=np.float64)
    out[:3, :3] = U @ np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Vt))]) @ Vt
    out[3] = (0.0, 0.0, 0.0, 1.0)
    return out


_normal_threads = 1  # normal_threads(n) sets it for a block


@contextmanager
def normal_threads(n: int):
    """Normals estimated on `n` threads inside the block (the trajectories stage gives a lone
    episode every core). A point's normal is its own neighbourhood's, so normals don't depend
    on the thread count (checked by a test); the registrations' sums, which would, stay on one."""
    global _normal_threads
    before, _normal_threads = _normal_threads, max(1, int(n))
    try:
        yield
    finally:
        _normal_threads = before


def _normals(points: np.ndarray, radius: float, max_nn: int = 30) -> np.ndarray:
    o3d = open3d_single_threaded()

    pc = _cloud(points)
    if _normal_threads > 1:
        o3d.utility.set_max_threads(_normal_threads)
    try:
        pc.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=radius, max_nn=max_nn))
    finally:
        if _normal_threads > 1:
            o3d.utility.set_max_threads(1)
    return np.asarray(pc.normals)


def score(source: np.ndarray, target: np.ndarray, T: np.ndarray, max_distance: float,
          method: str = "", normal_radius: float = 0.01) -> Registration:
    """Fitness and inlier RMSE of motion T, the same measure for every registrar.

    Fitness: share of moved source points with a target point within `max_distance`.
    Inlier RMSE: RMS distance of those points to the target's local surface (point-to-plane),
    not to the nearest target point: two samplings of one surface never share points, and
    their point-to-point distances measure the sampling density, not the alignment."""
    from scipy.spatial import cKDTree

    T = rigid(T)
    source, target = np.asarray(source, dtype=np.float64), np.asarray(target, dtype=np.float64)
    if len(source) == 0 or len(target) < 3:
        return Registration(T, 0.0, float("inf"), method)
    moved = source @ T[:3, :3].T + T[:3, 3]
    dist, idx = cKDTree(target).query(moved, distance_upper_bound=max_distance)
    ok = np.isfinite(dist)
    if not ok.any():
        return Registration(T, 0.0, float("inf"), method)
    normals = _normals(target, normal_radius)
    plane = np.einsum("ij,ij->i", moved[ok] - target[idx[ok]], normals[idx[ok]])
    return Registration(T, float(ok.mean()), float(np.sqrt(np.mean(plane ** 2))), method)


def _downsample(points: np.ndarray, voxel: float) -> np.ndarray:
    if voxel <= 0:
        return np.asarray(points, dtype=np.float64)
    return np.asarray(_cloud(points).voxel_down_sample(voxel).points)


class Open3dPointToPlane:
    """Open3D point-to-plane ICP with the configured robust kernel."""

    def __init__(self, params: TrajectoryParams):
        self.p = params

    def _kernel(self):
        o3d = open3d_single_threaded()

        reg = o3d.pipelines.registration
        k = self.p.kernel
        if k.kind == "tukey":
            return reg.TukeyLoss(k=k.scale_m)
        if k.kind == "huber":
            return reg.HuberLoss(k=k.scale_m)
        return reg.L2Loss()

    def __call__(self, source, target, init) -> Registration:
        o3d = open3d_single_threaded()
        reg = o3d.pipelines.registration
        src = _cloud(_downsample(source, self.p.voxel_m))
        tgt = _cloud(_downsample(target, self.p.voxel_m))
        tgt.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(
            radius=self.p.normal_radius_m, max_nn=self.p.normal_max_nn))
        r = reg.registration_icp(
            src, tgt, self.p.max_correspondence_m, np.asarray(init, dtype=np.float64),
            reg.TransformationEstimationPointToPlane(self._kernel()),
            reg.ICPConvergenceCriteria(1e-7, 1e-7, self.p.max_iterations))
        return score(source, target, r.transformation, self.p.max_correspondence_m, "point_to_plane",
                     self.p.normal_radius_m)


def _robust_weights(residuals: np.ndarray, kind: str, k: float) -> np.ndarray:
    if kind == "tukey":
        return np.where(residuals < k, (1 - (residuals / k) ** 2) ** 2, 0.0)
    if kind == "huber":
        return np.where(residuals <= k, 1.0, k / np.maximum(residuals, 1e-12))
    return np.ones_like(residuals)


def weighted_kabsch(src: np.ndarray, dst: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Rigid T minimising sum w |T src - dst|^2 (Umeyama without scale)."""
    w = w / w.sum()
    cs, cd = w @ src, w @ dst
    H = (src - cs).T @ ((dst - cd) * w[:, None])
    U, _, Vt = np.linalg.svd(H)
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(Vt.T @ U.T))])
    R = Vt.T @ D @ U.T
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, cd - R @ cs
    return T


class PointToPoint:
    """Point-to-point ICP by iteratively reweighted Kabsch (robust kernel on distances)."""

    def __init__(self, params: TrajectoryParams):
        self.p = params

    def __call__(self, source, target, init) -> Registration:
        from scipy.spatial import cKDTree

        src = _downsample(source, self.p.voxel_m)
        tgt = _downsample(target, self.p.voxel_m)
        tree = cKDTree(tgt)
        T = np.asarray(init, dtype=np.float64).copy()
        for _ in range(self.p.max_iterations):
            moved = src @ T[:3, :3].T + T[:3, 3]
            dist, idx = tree.query(moved, distance_upper_bound=self.p.max_correspondence_m)
            ok = np.isfinite(dist)
            if ok.sum() < 3:
                break
            w = _robust_weights(dist[ok], self.p.kernel.kind, self.p.kernel.scale_m)
            if w.sum() <= 0:
                break
            step = weighted_kabsch(moved[ok], tgt[idx[ok]], w)
            T = step @ T
            if np.linalg.norm(step[:3, 3]) < 1e-7 and np.abs(step[:3, :3] - np.eye(3)).max() < 1e-8:
                break
        return score(source, target, T, self.p.max_correspondence_m, "point_to_point", self.p.normal_radius_m)


class KissIcpRegistrar:
    """kiss_icp.KissICP for one step: its voxel map holds the target, then the source is
    registered from the guess; the pose it returns maps source points onto the target."""

    def __init__(self, params: TrajectoryParams):
        from kiss_icp.config import KISSConfig

        self.p = params
        k = params.kiss_icp
        cfg = KISSConfig()
        cfg.data.deskew = False  # object clouds are instantaneous, not a rotating LiDAR sweep
        cfg.data.min_range, cfg.data.max_range = 0.0, 100.0
        cfg.mapping.voxel_size = k.voxel_m
        cfg.mapping.max_points_per_voxel = k.max_points_per_voxel
        cfg.adaptive_threshold.fixed_threshold = k.fixed_threshold_m
        cfg.registration.max_num_iterations = k.max_iterations
        cfg.registration.convergence_criterion = k.convergence
        cfg.registration.max_num_threads = 1  # the executor already runs one episode per core
        self.config = cfg

    def __call__(self, source, target, init) -> Registration:
        from kiss_icp.kiss_icp import KissICP

        kiss = KissICP(self.config)
        target = np.asarray(target, dtype=np.float64)
        source = np.asarray(source, dtype=np.float64)
        kiss.register_frame(target, np.zeros(len(target)))  # empty map: pose stays identity
        kiss.last_pose, kiss.last_delta = np.eye(4), np.asarray(init, dtype=np.float64)
        kiss.register_frame(source, np.zeros(len(source)))
        return score(source, target, kiss.last_pose, self.p.max_correspondence_m, "kiss_icp",
                     self.p.normal_radius_m)


def fpfh(points: np.ndarray, g: GlobalRegistrationParams) -> tuple[np.ndarray, np.ndarray]:
    """Voxel-downsampled points (K, 3) and their FPFH descriptors (K, 33)."""
    o3d = open3d_single_threaded()

    pc = _cloud(points).voxel_down_sample(g.voxel_m)
    pc.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=g.normal_radius_m, max_nn=30))
    f = o3d.pipelines.registration.compute_fpfh_feature(
        pc, o3d.geometry.KDTreeSearchParamHybrid(radius=g.feature_radius_m, max_nn=100))
    return np.asarray(pc.points), np.asarray(f.data).T


def _kabsch_batch(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Rigid transforms (N, 4, 4) mapping point sets a (N, k, 3) onto b (N, k, 3)."""
    ca, cb = a.mean(axis=1, keepdims=True), b.mean(axis=1, keepdims=True)
    H = np.swapaxes(a - ca, 1, 2) @ (b - cb)
    U, _, Vt = np.linalg.svd(H)
    d = np.sign(np.linalg.det(np.swapaxes(Vt, 1, 2) @ np.swapaxes(U, 1, 2)))
    D = np.tile(np.eye(3), (len(a), 1, 1))
    D[:, 2, 2] = d
    R = np.swapaxes(Vt, 1, 2) @ D @ np.swapaxes(U, 1, 2)
    T = np.tile(np.eye(4), (len(a), 1, 1))
    T[:, :3, :3] = R
    T[:, :3, 3] = cb[:, 0] - np.einsum("nij,nj->ni", R, ca[:, 0])
    return T


def _refit(T: np.ndarray, a: np.ndarray, b: np.ndarray, threshold: float) -> np.ndarray:
    """Kabsch on every correspondence that hypothesis T explains."""
    inl = np.linalg.norm(a @ T[:3, :3].T + T[:3, 3] - b, axis=1) < threshold
    return _kabsch_batch(a[inl][None], b[inl][None])[0] if inl.sum() >= 3 else T


def global_registration(source: np.ndarray, target: np.ndarray, g: GlobalRegistrationParams,
                        max_distance: float) -> Registration:
    """FPFH features + RANSAC motion from source to target, no initial guess needed.

    Open3D computes the features; the RANSAC is ours, in numpy with a seeded generator:
    Open3D's own RANSAC gave different motions for the same clouds from run to run (its
    threads draw their own random numbers), and a stage must give the same artifact twice."""
    from scipy.spatial import cKDTree

    src, fs = fpfh(source, g)
    tgt, ft = fpfh(target, g)
    if len(src) < 3 or len(tgt) < 3:
        return score(source, target, np.eye(4), max_distance, "fpfh_ransac")
    # mutual nearest neighbours in feature space are the candidate correspondences
    s2t = cKDTree(ft).query(fs)[1]
    t2s = cKDTree(fs).query(ft)[1]
    pairs = np.flatnonzero(t2s[s2t] == np.arange(len(src)))
    if len(pairs) < 3:
        pairs = np.arange(len(src))  # too few mutual matches: use every source's best match
    a, b = src[pairs], tgt[s2t[pairs]]
    rng = np.random.default_rng(g.seed)
    tree = cKDTree(tgt)
    best_T, best_fit = np.eye(4), -1.0
    per_batch = 1000
    for _ in range(max(1, g.max_iterations // per_batch)):
        pick = rng.integers(0, len(a), size=(per_batch, 3))
        sa, sb = a[pick], b[pick]
        # the three source-target pairs must span similar triangles (cheap rejection)
        la = np.linalg.norm(sa - np.roll(sa, 1, axis=1), axis=2)
        lb = np.linalg.norm(sb - np.roll(sb, 1, axis=1), axis=2)
        ok = np.all(np.minimum(la, lb) >= 0.9 * np.maximum(la, lb), axis=1) & (la.min(axis=1) > 1e-6)
        ok &= (pick[:, 0] != pick[:, 1]) & (pick[:, 1] != pick[:, 2]) & (pick[:, 0] != pick[:, 2])
        if not ok.any():
            continue
        Ts = _kabsch_batch(sa[ok], sb[ok])
        moved = np.einsum("nij,mj->nmi", Ts[:, :3, :3], a) + Ts[:, None, :3, 3]
        inliers = (np.linalg.norm(moved - b[None], axis=2) < g.distance_threshold_m).sum(axis=1)
        # correspondence inliers shortlist; the whole cloud's overlap decides (FPFH matches
        # are ~10% right, so a wrong pose can collect as many matches as the right one)
        for k in np.argsort(-inliers)[:10]:
            T = _refit(Ts[k], a, b, g.distance_threshold_m)
            d = tree.query(src @ T[:3, :3].T + T[:3, 3], distance_upper_bound=g.distance_threshold_m)[0]
            fit = float(np.isfinite(d).mean())
            if fit > best_fit:
                best_T, best_fit = T, fit
        if best_fit >= g.confidence:
            break
    return score(source, target, best_T, max_distance, "fpfh_ransac")


# keyed by params `trajectories.method`
REGISTRARS: dict[str, Callable[[TrajectoryParams], Registrar]] = {
    "icp_point_to_plane": Open3dPointToPlane,
    "icp_point_to_point": PointToPoint,
    "kiss_icp": KissIcpRegistrar,
}


def make_registrar(params: TrajectoryParams) -> Registrar:
    if params.method not in REGISTRARS:
        raise ValueError(f"trajectories.method={params.method!r} is not one of {', '.join(REGISTRARS)}")
    return REGISTRARS[params.method](params)
