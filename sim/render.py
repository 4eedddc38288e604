"""Rendering the rig: per camera RGB, metric z-depth and task-label segmentation.

``RigRenderer`` owns one offscreen GL context + ``MjrContext`` (create it inside the worker
process that uses it; it is bound to its thread) and reuses it for every camera. Per camera
and frame it does two passes:

1. colour: RGB with lights/textures (fast mode: no MSAA, no shadows, no reflections);
2. segmentation (flat ID colours): geom ids and the depth buffer, read together. The ids are
   mapped geom -> body -> task label (1 = manipulated, 2.. = context, 0 = everything else);
   only ``objtype == mjOBJ_GEOM`` counts (sites are not drawn at all).

Depth comes from the segmentation pass, which is never multisampled, so it is exact z-depth
along the optical axis in metres (FACTS.md: never read depth from an MSAA colour pass).

Intrinsics/extrinsics of each MuJoCo camera convert to ``PinholeCamera`` (OpenCV convention)
with ``rig_cameras``; tests check that projecting the cup centre lands on the cup's pixels.
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from pipeline.geometry.camera import PinholeCamera, mujoco_cam_to_opencv  # noqa: E402


def rig_cameras(model: mujoco.MjModel, data: mujoco.MjData, names: list[str], width: int,
                height: int) -> dict[str, PinholeCamera]:
    """PinholeCamera per named MuJoCo camera (needs ``mj_forward`` / ``mj_kinematics`` first)."""
    out = {}
    for name in names:
        cid = model.camera(name).id
        if model.cam_projection[cid] != mujoco.mjtProjection.mjPROJ_PERSPECTIVE:
            raise ValueError(f"camera {name}: only perspective cameras are supported")
        T = mujoco_cam_to_opencv(data.cam_xpos[cid], data.cam_xmat[cid])
        # re-orthonormalise (float32 round-off in cam_xmat would fail strict pose checks)
        U, _, Vt = np.linalg.svd(T[:3, :3])
        T[:3, :3] = U @ Vt
        out[name] = PinholeCamera.from_fovy(float(model.cam_fovy[cid]), width, height, T_world_cam=T)
    return out


def geom_label_table(model: mujoco.MjModel, body_labels: dict[str, int]) -> np.ndarray:
    """(ngeom,) uint8: the task label of every geom through its body (0 if unlabelled)."""
    body_lut = np.zeros(model.nbody, np.uint8)
    for body, label in body_labels.items():
        body_lut[model.body(body).id] = label
    return body_lut[model.geom_bodyid]


class RigRenderer:
    """Renders every rig camera: ``render(data) -> (rgb, depth, labels)`` stacked per camera
    as (C, H, W, 3) uint8, (C, H, W) float32 metres (0 where nothing), (C, H, W) uint8."""

    def __init__(self, model: mujoco.MjModel, cameras: list[str], width: int, height: int,
                 body_labels: dict[str, int] | None = None, fast: bool = True,
                 max_geom: int = 2000) -> None:
        if width > model.vis.global_.offwidth or height > model.vis.global_.offheight:
            raise ValueError(f"render size {width}x{height} exceeds the model's offscreen buffer "
                             f"{model.vis.global_.offwidth}x{model.vis.global_.offheight}")
        self.model, self.width, self.height, self.fast = model, width, height, fast
        self.cameras = list(cameras)
        self._cam_ids = [model.camera(c).id for c in self.cameras]
        # MSAA samples are fixed when the framebuffer is made: set before the MjrContext.
        model.vis.quality.offsamples = 0 if fast else max(4, int(model.vis.quality.offsamples))
        self._gl = mujoco.GLContext(width, height)
        self._gl.make_current()
        self._ctx = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_150)
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self._ctx)
        self._ctx.readDepthMap = mujoco.mjtDepthMap.mjDEPTH_ZEROFAR
        self._scene = mujoco.MjvScene(model, maxgeom=max_geom)
        self._opt = mujoco.MjvOption()
        self._opt.sitegroup[:] = 0  # never draw sites (pad frames, TCP)
        self._cam = mujoco.MjvCamera()
        self._cam.type = mujoco.mjtCamera.mjCAMERA_FIXED
        self._rect = mujoco.MjrRect(0, 0, width, height)
        f = self._scene.flags
        f[mujoco.mjtRndFlag.mjRND_SHADOW] = not fast
        f[mujoco.mjtRndFlag.mjRND_REFLECTION] = False
        f[mujoco.mjtRndFlag.mjRND_SKYBOX] = False
        self._labels = geom_label_table(model, body_labels or {})
        # depth conversion (reversed-Z, as mujoco.Renderer does)
        extent = model.stat.extent
        self._znear = np.float32(model.vis.map.znear * extent)
        self._zfar = np.float32(model.vis.map.zfar * extent)
        c = -(self._zfar + self._znear) / (self._zfar - self._znear)
        d = -(np.float32(2) * self._zfar * self._znear) / (self._zfar - self._znear)
        self._c = np.float64(np.float32(-0.5) * c - np.float32(0.5))
        self._d = np.float64(np.float32(-0.5) * d)
        self._rgb_buf = np.empty((height, width, 3), np.uint8)
        self._seg_buf = np.empty((height, width, 3), np.uint8)
        self._depth_buf = np.empty((height, width), np.float32)

    # ------------------------------------------------------------------ rendering

    def render(self, data: mujoco.MjData, truth: bool = True
               ) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None]:
        """``truth=False``: the colour pass alone, (rgb, None, None): what a camera sees, at about
        half the cost, for a closed-loop step whose online depth is not the simulated sensor's."""
        C, H, W = len(self.cameras), self.height, self.width
        rgb = np.empty((C, H, W, 3), np.uint8)
        depth = np.empty((C, H, W), np.float32) if truth else None
        labels = np.empty((C, H, W), np.uint8) if truth else None
        self._gl.make_current()
        flags = self._scene.flags
        for k, cid in enumerate(self._cam_ids):
            self._cam.fixedcamid = cid
            mujoco.mjv_updateScene(self.model, data, self._opt, None, self._cam,
                                   mujoco.mjtCatBit.mjCAT_ALL, self._scene)
            # colour pass
            flags[mujoco.mjtRndFlag.mjRND_SEGMENT] = False
            flags[mujoco.mjtRndFlag.mjRND_IDCOLOR] = False
            mujoco.mjr_render(self._rect, self._scene, self._ctx)
            mujoco.mjr_readPixels(self._rgb_buf, None, self._rect, self._ctx)
            rgb[k] = self._rgb_buf[::-1]
            if not truth:
                continue
            # segmentation pass: ids + depth
            flags[mujoco.mjtRndFlag.mjRND_SEGMENT] = True
            flags[mujoco.mjtRndFlag.mjRND_IDCOLOR] = True
            mujoco.mjr_render(self._rect, self._scene, self._ctx)
            mujoco.mjr_readPixels(self._seg_buf, self._depth_buf, self._rect, self._ctx)
            flags[mujoco.mjtRndFlag.mjRND_SEGMENT] = False
            flags[mujoco.mjtRndFlag.mjRND_IDCOLOR] = False
            labels[k] = self._decode_labels(self._seg_buf)[::-1]
            depth[k] = self._metric_depth(self._depth_buf)[::-1]
        return rgb, depth, labels

    def _decode_labels(self, seg: np.ndarray) -> np.ndarray:
        s = seg.astype(np.int32)
        segid = s[..., 0] + (s[..., 1] << 8) + (s[..., 2] << 16)  # 0 = background
        n = self._scene.ngeom
        lut = np.zeros(n + 1, np.uint8)
        for i in range(n):
            g = self._scene.geoms[i]
            if g.segid >= 0 and g.objtype == mujoco.mjtObj.mjOBJ_GEOM and 0 <= g.objid < len(self._labels):
                lut[g.segid + 1] = self._labels[g.objid]
        return lut[np.minimum(segid, n)]

    def _metric_depth(self, buf: np.ndarray) -> np.ndarray:
        z = self._d / (buf.astype(np.float64) + self._c)
        z[buf <= 0] = 0.0  # nothing drawn (far plane)
        return z.astype(np.float32)

    # ------------------------------------------------------------------ lifetime

    def close(self) -> None:
        if getattr(self, "_ctx", None) is not None:
            self._gl.make_current()
            self._ctx.free()
            self._ctx = None
        if getattr(self, "_gl", None) is not None:
            self._gl.free()
            self._gl = None

    def __enter__(self) -> RigRenderer:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __del__(self) -> None:
        try:
            self.close()
        except Exception:
            pass
