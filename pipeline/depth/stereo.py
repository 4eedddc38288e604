"""Dense depth from a calibrated camera pair without learned weights: rectify + StereoSGBM.

Per pair (rig.json gives both poses) we rectify once with cv2.stereoRectify, run SGBM twice
per frame (left->right and, on mirrored images, right->left), keep pixels that pass the
left-right consistency check, and carry each view's disparity back into that camera's
ORIGINAL image through a precomputed map, so both cameras get depth in their own pixels.

Why each piece:
- the disparity search range comes from depth.min/max_depth_m and the rectified f*B, so a
  new rig needs no disparity tuning;
- both images are padded on the left by the largest disparity: SGBM otherwise marks the
  first min+num disparities columns invalid, which at 224 px would drop half the image;
- vertical pairs (one camera above the other) are handled by transposing the rectified
  images, so SGBM always searches along rows;
- a pair OpenCV's framing can't serve (strongly converging, or a baseline far out of the image
  planes: the focal length collapses, or a view falls outside its rectified image) is framed
  per view at the source focal length, each view with its own principal point along the
  baseline; SGBM then searches a known disparity offset (`_per_view_framing`).
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from pipeline.depth.base import DepthError, DepthResult, clip_depth_range
from pipeline.depth.config import DepthParams
from pipeline.formats import Rig
from pipeline.geometry.camera import PinholeCamera, pixel_grid
from pipeline.geometry.se3 import inverse

_SGBM_MODES = {"sgbm": cv2.STEREO_SGBM_MODE_SGBM, "sgbm_3way": cv2.STEREO_SGBM_MODE_SGBM_3WAY,
               "hh": cv2.STEREO_SGBM_MODE_HH}


# OpenCV's framing may enlarge the rectified images this much to keep the focal length; a
# pair that needs more (strongly converging, or a baseline far out of the image planes) is
# framed per view instead: at alpha=1 its focal length collapses (stack's converging preset:
# 215 -> 21 px, one disparity = 2 cm of depth at 0.6 m)
MAX_ENLARGE = 2.0
# per-view framing: source rays further than this from the rectified axis are left out of
# the rectified image (they would stretch it without bound; they get no depth)
MAX_RAY_DEG = 60.0
FRAMINGS = ("auto", "opencv", "per_view")


def _rectification(cam_a: PinholeCamera, cam_b: PinholeCamera, T_b_a: np.ndarray, size, sp, framing: str):
    """(R1, R2, P1, P2, rect_size, framing) for the pair, framing 'opencv' or 'per_view' (or
    'auto': OpenCV's where it keeps the focal length within MAX_ENLARGE x and the views inside
    their rectified images, else per view)."""

    def rectify(rect_size):
        return cv2.stereoRectify(
            cam_a.K, cam_a.dist, cam_b.K, cam_b.dist, size, T_b_a[:3, :3], T_b_a[:3, 3:].copy(),
            flags=cv2.CALIB_ZERO_DISPARITY, alpha=sp.rectify_alpha, newImageSize=rect_size)

    R1, R2, P1, P2 = rectify(size)[:4]
    f_source = min(cam_a.fx, cam_b.fx)
    if framing not in FRAMINGS:
        raise ValueError(f"stereo framing: expected one of {FRAMINGS}, got {framing!r}")
    if framing == "auto" and sp.rectified_scale <= 0:
        # OpenCV's framing unless it loses the focal length beyond what MAX_ENLARGE gives back,
        # or it leaves a view mostly outside its rectified image (a degenerate solution)
        keep_focal = f_source / P1[0, 0] if P1[0, 0] > 0 else np.inf
        inside = min(_inside_fraction(c, R, P, size) for c, R, P in ((cam_a, R1, P1), (cam_b, R2, P2)))
        framing = "opencv" if keep_focal <= MAX_ENLARGE and inside >= 0.5 else "per_view"
    if framing == "per_view":
        P1, P2, rect_size = _per_view_framing((cam_a, cam_b), (R1, R2), T_b_a, f_source, size)
        return R1, R2, P1, P2, rect_size, framing
    # keeping every source pixel (alpha=1) of a converging pair shrinks the focal length;
    # enlarge the rectified image so it keeps the source's (at most MAX_ENLARGE x)
    scale = sp.rectified_scale if sp.rectified_scale > 0 else float(np.clip(f_source / P1[0, 0], 1.0, MAX_ENLARGE))
    rect_size = (int(round(size[0] * scale)), int(round(size[1] * scale)))
    R1, R2, P1, P2 = rectify(rect_size)[:4]
    return R1, R2, P1, P2, rect_size, "opencv"


def _source_rays(cam: PinholeCamera, R: np.ndarray) -> np.ndarray:
    """Rays of every 4th source pixel in the rectified camera frame (N, 3)."""
    uv = pixel_grid(cam.width, cam.height)[::4, ::4].reshape(-1, 1, 2)
    xy = cv2.undistortPoints(uv, cam.K, cam.dist).reshape(-1, 2)
    return np.concatenate([xy, np.ones((len(xy), 1))], 1) @ R.T


def _inside_fraction(cam: PinholeCamera, R: np.ndarray, P: np.ndarray, size) -> float:
    """Fraction of the source pixels that land in front of and inside the rectified image."""
    rays = _source_rays(cam, R)
    front = rays[:, 2] > 1e-6
    uv = rays[front, :2] / rays[front, 2:] * np.diag(P)[:2] + P[:2, 2]
    inside = (uv >= -0.5).all(1) & (uv[:, 0] < size[0] - 0.5) & (uv[:, 1] < size[1] - 0.5)
    return float(inside.sum() / len(rays))


def _per_view_framing(cams, Rs, T_b_a: np.ndarray, f: float, size):
    """Rectified projections at the source focal length f, each view framed on its own rays.

    OpenCV gives both views one principal point (zero disparity at infinity) and, at alpha=1,
    a focal length small enough to hold every source pixel of both. Here each view keeps its
    own principal point along the baseline (so its rectified image holds its own rays), the
    other axis is shared (rows must match) and cut to what both views see. The disparity
    SGBM measures is then offset by the principal points' difference (StereoPair.disp_offset).
    """
    # camera b's centre in the rectified frame of a: the baseline, along x (or y) by construction
    baseline = Rs[0] @ (-T_b_a[:3, :3].T @ T_b_a[:3, 3])
    axis, other = (1, 0) if abs(baseline[1]) > abs(baseline[0]) else (0, 1)
    lo, hi = [], []
    for cam, R in zip(cams, Rs):
        rays = _source_rays(cam, R)
        keep = rays[:, 2] > np.cos(np.radians(MAX_RAY_DEG)) * np.linalg.norm(rays, axis=1)
        if not keep.any():
            raise DepthError("stereo: a camera looks away from the pair's rectified direction; "
                             "choose another depth.stereo.pairs entry or depth.backend")
        p = f * rays[keep, :2] / rays[keep, 2:]
        lo.append(p.min(0))
        hi.append(p.max(0))
    lo, hi = np.array(lo), np.array(hi)
    shared_lo, shared_hi = lo[:, other].max(), hi[:, other].min()
    if shared_hi <= shared_lo:
        raise DepthError("stereo: the two views share no rectified rows; they see different parts of the scene")
    extent = np.zeros(2)
    extent[axis] = (hi[:, axis] - lo[:, axis]).max()
    extent[other] = shared_hi - shared_lo
    # no larger than OpenCV's framing may grow: a wider view costs SGBM time in proportion
    shrink = min(1.0, MAX_ENLARGE * size[0] / extent[0], MAX_ENLARGE * size[1] / extent[1])
    f, lo, extent = f * shrink, lo * shrink, extent * shrink
    rect_size = (int(math.ceil(extent[0])) + 1, int(math.ceil(extent[1])) + 1)
    Ps = []
    for i in range(2):
        c = np.zeros(2)
        c[axis] = math.ceil(-lo[i, axis])  # integer principal points: an integer disparity offset
        c[other] = math.ceil(-shared_lo * shrink)
        Ps.append(np.array([[f, 0, c[0], 0], [0, f, c[1], 0], [0, 0, 1, 0]], np.float64))
    Ps[1][axis, 3] = -f * baseline[axis]  # as cv2.stereoRectify writes it: P2 = K [I | -c_b]
    return Ps[0], Ps[1], rect_size


class StereoPair:
    """Rectification and matching for cameras (a, b); `depth(img_a, img_b)` gives both views."""

    def __init__(self, names: tuple[str, str], cam_a: PinholeCamera, cam_b: PinholeCamera,
                 params: DepthParams, framing: str = "auto"):
        self.names = names
        self.params = params
        sp = params.stereo
        if (cam_a.width, cam_a.height) != (cam_b.width, cam_b.height):
            raise DepthError(f"stereo pair {names[0]}/{names[1]}: cameras differ in image size")
        size = (cam_a.width, cam_a.height)
        T_b_a = inverse(cam_b.T_world_cam) @ cam_a.T_world_cam  # x_b = R x_a + t
        baseline = float(np.linalg.norm(T_b_a[:3, 3]))
        if baseline < 1e-3:
            raise DepthError(f"stereo pair {names[0]}/{names[1]}: camera centres {baseline * 1000:.2f} mm "
                             "apart in rig.json; stereo needs a baseline")

        R1, R2, P1, P2, rect_size, self.framing = _rectification(cam_a, cam_b, T_b_a, size, sp, framing)
        self.vertical = bool(abs(P2[1, 3]) > abs(P2[0, 3]))
        axis = 1 if self.vertical else 0
        # sign of the rectified offset says which view has the larger coordinate ("left")
        self.a_is_left = bool(P2[axis, 3] < 0)
        self.fB = abs(float(P2[axis, 3]))  # rectified focal length (px) x baseline (m)
        d_min = max(0, int(math.floor(self.fB / params.max_depth_m)))
        d_max = int(math.ceil(self.fB / params.min_depth_m))
        self.min_disp = d_min
        self.num_disp = max(16, int(math.ceil((d_max - d_min) / 16)) * 16)
        # measured disparity = true disparity + offset, where the two views' principal points
        # differ along the baseline (per-view framing; 0 with OpenCV's common principal point)
        P_left = P1 if self.a_is_left else P2
        P_right = P2 if self.a_is_left else P1
        self.disp_offset = int(round(P_left[axis, 2] - P_right[axis, 2]))
        if d_min + self.disp_offset < 0:
            # SGBM leaves its last -minDisparity columns unmatched: move the left view's content
            # over (a wider image) until no measured disparity is negative
            shift = -(d_min + self.disp_offset)
            P_left[axis, 2] += shift
            rect_size = tuple(n + shift if i == axis else n for i, n in enumerate(rect_size))
            self.disp_offset += shift
        self.rect_size = rect_size
        self.rect_maps = [cv2.initUndistortRectifyMap(c.K, c.dist, R, P, rect_size, cv2.CV_16SC2)
                          for c, R, P in ((cam_a, R1, P1), (cam_b, R2, P2))]
        self.back_maps = [self._back_map(c, R, P) for c, R, P in ((cam_a, R1, P1), (cam_b, R2, P2))]
        self.pad = self.min_disp + self.disp_offset + self.num_disp
        cn = 3 if sp.colour else 1
        bs = sp.block_size
        self.matcher = cv2.StereoSGBM_create(
            minDisparity=self.min_disp + self.disp_offset, numDisparities=self.num_disp, blockSize=bs,
            P1=sp.p1_scale * cn * bs * bs, P2=sp.p2_scale * cn * bs * bs, disp12MaxDiff=-1,
            preFilterCap=sp.pre_filter_cap, uniquenessRatio=sp.uniqueness_ratio,
            speckleWindowSize=sp.speckle_window, speckleRange=sp.speckle_range,
            mode=_SGBM_MODES[sp.mode])

    @staticmethod
    def _back_map(cam: PinholeCamera, R: np.ndarray, P: np.ndarray):
        """For each ORIGINAL pixel: where it lies in the rectified image (map_x, map_y) and the
        factor k with z_original = k * Z_rectified along that pixel's ray."""
        uv = pixel_grid(cam.width, cam.height).reshape(-1, 1, 2).astype(np.float64)
        rect = cv2.undistortPoints(uv, cam.K, cam.dist, R=R, P=P).reshape(cam.height, cam.width, 2)
        f, cx, cy = P[0, 0], P[0, 2], P[1, 2]
        ray_rect = np.stack([(rect[..., 0] - cx) / f, (rect[..., 1] - cy) / P[1, 1],
                             np.ones(rect.shape[:2])], axis=-1)
        k = ray_rect @ R[:, 2]  # (R^T ray)_z: R maps original -> rectified camera coordinates
        return rect[..., 0].astype(np.float32), rect[..., 1].astype(np.float32), k.astype(np.float32)

    # ------------------------------------------------------------------ per frame

    def _rectify(self, img: np.ndarray, which: int) -> np.ndarray:
        m1, m2 = self.rect_maps[which]
        out = cv2.remap(img, m1, m2, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)
        return np.ascontiguousarray(out.transpose(1, 0, 2)) if self.vertical else out

    def _match(self, left: np.ndarray, right: np.ndarray) -> np.ndarray:
        """True disparity (px, float32, <= 0 invalid) for every pixel of `left`."""
        if not self.params.stereo.colour:  # grey: ~1.5x faster SGBM, blurrier object rims
            left, right = cv2.cvtColor(left, cv2.COLOR_RGB2GRAY), cv2.cvtColor(right, cv2.COLOR_RGB2GRAY)
        pad = ((0, 0), (self.pad, 0)) + (((0, 0),) if left.ndim == 3 else ())
        raw = self.matcher.compute(np.pad(left, pad, mode="edge"), np.pad(right, pad, mode="edge"))
        disp = raw[:, self.pad:].astype(np.float32) / 16.0  # SGBM: fixed point, 4 fractional bits
        if self.disp_offset:
            disp -= self.disp_offset
        disp[disp < max(self.min_disp, 0.5)] = 0
        return disp

    def _lr_check(self, d_left: np.ndarray, d_right: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Disagreement |d_l(u) - d_r(u - d_l)| per left pixel (inf where no partner)."""
        h, w = d_left.shape
        u = np.arange(w, dtype=np.float32)[None, :]
        partner = np.rint(u - (d_left + self.disp_offset)).astype(np.int64)
        ok = (d_left > 0) & (partner >= 0) & (partner < w)
        rows = np.broadcast_to(np.arange(h)[:, None], (h, w))
        diff = np.full((h, w), np.inf, np.float32)
        d_r = d_right[rows[ok], partner[ok]]
        diff[ok] = np.where(d_r > 0, np.abs(d_left[ok] - d_r), np.inf)
        return diff, ok

    def _texture(self, img: np.ndarray) -> np.ndarray:
        """Grey-level standard deviation (0-255) over each pixel's matching window. SGBM
        happily invents disparities on blank surfaces (a plain red cup, a grey wall) by
        smoothing in from their edges: low texture = low confidence, or no depth at all."""
        grey = cv2.cvtColor(img, cv2.COLOR_RGB2GRAY).astype(np.float32)
        k = (self.params.stereo.block_size + 2,) * 2
        mean = cv2.boxFilter(grey, -1, k)
        return np.sqrt(np.maximum(cv2.boxFilter(grey * grey, -1, k) - mean * mean, 0))

    def disparities(self, img_a: np.ndarray, img_b: np.ndarray):
        """Rectified disparity and left-right disagreement for view a and view b."""
        ra, rb = self._rectify(img_a, 0), self._rectify(img_b, 1)
        left, right = (ra, rb) if self.a_is_left else (rb, ra)
        d_l = self._match(left, right)
        # right view's disparity: mirror both images and swap roles, then mirror back
        d_r = self._match(np.ascontiguousarray(right[:, ::-1]), np.ascontiguousarray(left[:, ::-1]))[:, ::-1]
        tex_l, tex_r = self._texture(left), self._texture(right)
        sp = self.params.stereo
        d_l[tex_l < sp.min_texture] = 0
        d_r[tex_r < sp.min_texture] = 0
        if self.params.stereo.lr_check:
            diff_l, _ = self._lr_check(d_l, d_r)
            diff_r, _ = self._lr_check(d_r[:, ::-1], d_l[:, ::-1])
            diff_r = diff_r[:, ::-1]
        else:
            diff_l = np.where(d_l > 0, 0, np.inf).astype(np.float32)
            diff_r = np.where(d_r > 0, 0, np.inf).astype(np.float32)
        out = [(d_l, diff_l, tex_l), (d_r, diff_r, tex_r)]
        return out if self.a_is_left else out[::-1]

    def _to_original(self, disp: np.ndarray, diff: np.ndarray, texture: np.ndarray, which: int):
        """Depth and confidence in the camera's original image from its rectified disparity.
        Confidence = left-right agreement x texture, each in [0, 1]."""
        sp = self.params.stereo
        max_diff = sp.lr_max_diff_px
        disp = np.where(diff <= max_diff, disp, 0).astype(np.float32)
        if sp.edge_max_jump_px > 0:
            # SGBM's window drags the foreground's disparity over the background next to
            # it; the fattened band is the high side of a jump, so drop the pixels that sit
            # above their neighbourhood's minimum (the background side stays)
            k = np.ones((2 * sp.edge_radius_px + 1,) * 2, np.uint8)
            big = np.float32(disp.max(initial=0) + 1)
            lo = -cv2.dilate(np.where(disp > 0, -disp, -big).astype(np.float32), k)
            disp[(disp - lo) > sp.edge_max_jump_px] = 0
        agree = 1.0 - np.minimum(diff, max_diff) / (2 * max_diff)  # 1 .. 0.5 within the check
        textured = np.minimum(texture / sp.full_texture, 1.0) if sp.full_texture > 0 else 1.0
        conf = np.where(disp > 0, agree * textured, 0).astype(np.float32)
        if self.vertical:
            disp, conf = np.ascontiguousarray(disp.T), np.ascontiguousarray(conf.T)
        map_x, map_y, k = self.back_maps[which]
        # nearest: interpolating disparity across an object edge invents flying pixels
        d = cv2.remap(disp, map_x, map_y, cv2.INTER_NEAREST, borderMode=cv2.BORDER_CONSTANT, borderValue=0)
        c = cv2.remap(conf, map_x, map_y, cv2.INTER_NEAREST, borderMode=cv2.BORDER_CONSTANT, borderValue=0)
        with np.errstate(divide="ignore"):
            z = np.where(d > 0, self.fB / np.maximum(d, 1e-6) * k, 0).astype(np.float32)
        return z, np.where(z > 0, c, 0).astype(np.float32)

    def depth(self, img_a: np.ndarray, img_b: np.ndarray):
        """((depth_a, conf_a), (depth_b, conf_b)) in each camera's original pixels."""
        (da, ea, ta), (db, eb, tb) = self.disparities(img_a, img_b)
        return self._to_original(da, ea, ta, 0), self._to_original(db, eb, tb, 1)


class StereoDepth:
    """depth.backend = stereo: every configured pair; a camera in several pairs keeps the first
    pair's depth and fills its holes from the next."""

    def __init__(self, params: DepthParams):
        self.params = params
        self._pairs: dict[tuple[str, str], StereoPair] = {}

    def pairs_for(self, rig: Rig) -> list[tuple[str, str]]:
        names = list(rig.cameras)
        pairs = [tuple(p) for p in self.params.stereo.pairs] or [tuple(names[:2])]
        if len(names) < 2:
            raise DepthError(f"depth.backend=stereo needs two cameras; rig.json names {names}")
        for p in pairs:
            unknown = [n for n in p if n not in rig.cameras]
            if unknown or len(p) != 2 or p[0] == p[1]:
                raise DepthError(f"depth.stereo.pairs: {list(p)} is not a pair of distinct rig cameras {names}")
        return pairs

    def _pair(self, rig: Rig, names: tuple[str, str]) -> StereoPair:
        key = (names, tuple(rig.cameras[n].T_world_cam.tobytes() + rig.cameras[n].K.tobytes() for n in names))
        if key not in self._pairs:
            self._pairs[key] = StereoPair(names, rig.cameras[names[0]], rig.cameras[names[1]], self.params)
        return self._pairs[key]

    def __call__(self, episode, rig, frames, frame_indices=None) -> DepthResult:
        cams = list(rig.cameras)
        n_frames = len(next(iter(frames.values())))
        c0 = rig.cameras[cams[0]]
        depth = np.zeros((len(cams), n_frames, c0.height, c0.width), np.float32)
        conf = np.zeros_like(depth)
        for names in self.pairs_for(rig):
            pair = self._pair(rig, names)
            ia, ib = cams.index(names[0]), cams.index(names[1])
            for t in range(n_frames):
                (za, ca), (zb, cb) = pair.depth(frames[names[0]][t], frames[names[1]][t])
                for i, z, c in ((ia, za, ca), (ib, zb, cb)):
                    hole = depth[i, t] <= 0
                    depth[i, t][hole], conf[i, t][hole] = z[hole], c[hole]
            _check_pair_matched(depth[[ia, ib]], names, episode, self.params)
        depth = clip_depth_range(depth, self.params)
        conf = np.where(depth > 0, conf, 0).astype(np.float32)
        pair_info = {f"{k[0][0]}/{k[0][1]}": {"fB_px_m": p.fB, "vertical": p.vertical,
                                              "disparities": [p.min_disp, p.min_disp + p.num_disp]}
                     for k, p in self._pairs.items()}
        return DepthResult(depth, conf, cams, info={"pairs": pair_info})


def _check_pair_matched(depth_ab: np.ndarray, names, episode, params: DepthParams) -> None:
    """A pair with (almost) no consistent disparity means images and calibration disagree."""
    frac = (depth_ab > 0).mean(axis=(2, 3))  # (2, T)
    min_frac = params.stereo.min_valid_fraction
    if frac.mean() < min_frac:
        raise DepthError(
            f"episode {episode.dir}: stereo pair {names[0]}/{names[1]}: only {100 * frac.mean():.2f}% of "
            f"pixels found a consistent disparity (need {100 * min_frac:.1f}%); the rig.json calibration "
            "probably does not match the videos (swapped cameras, wrong T_world_cam or K)")
