"""depth.backend = vggt: an adapter for VGGT (Wang et al. 2025, facebookresearch/vggt).

VGGT is not on PyPI and no weights ship with ocra, so both are checked when the backend is
constructed (before any episode runs) and a missing one fails with the install route and where
the file goes. What the adapter relies on is VGGT's documented contract:

- input: images (B, S, 3, H, W) float in [0, 1], W = 518 and H a multiple of 14 (its patch);
- output dict: "depth" (B, S, H, W, 1), "depth_conf" (B, S, H, W) (>= 1, higher = surer),
  "pose_enc" (B, S, 9) = [translation (3), quaternion (4, x y z w), fov_h, fov_w];
- `vggt.utils.pose_enc.pose_encoding_to_extri_intri(pose_enc, (H, W))` -> extrinsics
  (B, S, 3, 4) OpenCV camera-from-world with the first image's camera as world, intrinsics.

Frames are fed in windows of `frames_per_window` time steps, all cameras of a step together,
time-major, so the first image of every window is the reference camera. Each window is one
normalisation, i.e. one scale group for `pipeline.depth.scale`. Depth and confidence are
resampled back to each camera's resolution.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from pipeline.depth.base import DepthError, DepthResult
from pipeline.depth.config import DepthParams

VGGT_REPO = "https://github.com/facebookresearch/vggt"
INSTALL_ROUTE = (f"install the vggt package from its repository (`pip install git+{VGGT_REPO}`; "
                 "it is not on PyPI)")
WEIGHTS_ROUTE = ("download the VGGT-1B weights (Hugging Face `facebook/VGGT-1B`, model.safetensors "
                 "or model.pt, ~5 GB) on a machine with internet access")


def import_vggt():
    """(VGGT class, pose_encoding_to_extri_intri) or a DepthError saying how to install them."""
    try:
        import vggt  # noqa: F401
    except ImportError:
        raise DepthError(f"depth.backend=vggt: the `vggt` package is not installed; {INSTALL_ROUTE}") from None
    try:
        try:
            from vggt.models.vggt import VGGT
        except ImportError:
            from vggt.models import VGGT
        from vggt.utils.pose_enc import pose_encoding_to_extri_intri
    except ImportError as e:
        raise DepthError(f"depth.backend=vggt: the installed `vggt` package lacks the model code ({e}); "
                         f"{INSTALL_ROUTE}") from None
    return VGGT, pose_encoding_to_extri_intri


def preflight(params: DepthParams):
    """Check package and checkpoint without loading weights: (VGGT, decoder, checkpoint path)."""
    VGGT, decode = import_vggt()
    ckpt = Path(params.vggt.checkpoint).expanduser()
    if not ckpt.is_file():
        raise DepthError(f"depth.backend=vggt: no checkpoint at {ckpt}; {WEIGHTS_ROUTE} and put the "
                         f"file at {ckpt} (or point depth.vggt.checkpoint at it)")
    return VGGT, decode, ckpt


def load_state_dict(path: Path) -> dict:
    import torch

    if path.suffix == ".safetensors":
        from safetensors.torch import load_file

        return load_file(str(path))
    state = torch.load(str(path), map_location="cpu", weights_only=True)  # no pickled code
    return state.get("model", state) if isinstance(state, dict) else state


def network_size(width: int, height: int, resolution: int = 518) -> tuple[int, int]:
    """VGGT's input (width, height): width = resolution, height keeps the aspect ratio rounded
    to a multiple of 14. (VGGT's own loader also centre-crops tall images to 518; we keep all
    pixels so depth maps back onto the whole camera image.)"""
    h = max(14, int(round(height * resolution / width / 14.0)) * 14)
    return resolution, h


class VggtDepth:
    """Up-to-scale depth + camera poses from VGGT; made metric by pipeline.depth.scale."""

    def __init__(self, params: DepthParams):
        self.params = params
        vp = params.vggt
        VGGT, self._decode_pose, ckpt = preflight(params)
        import torch

        self._torch = torch
        try:
            state = load_state_dict(ckpt)
        except Exception as e:  # noqa: BLE001 - any unreadable file gets the same advice
            raise DepthError(f"depth.backend=vggt: cannot read checkpoint {ckpt} ({type(e).__name__}: {e}); "
                             f"{WEIGHTS_ROUTE}") from None
        model = VGGT()
        missing, unexpected = model.load_state_dict(state, strict=False)
        if missing:
            raise DepthError(f"depth.backend=vggt: checkpoint {ckpt} does not fit the installed VGGT "
                             f"model ({len(missing)} missing tensors, e.g. {missing[0]}); {WEIGHTS_ROUTE}")
        self.device = torch.device(vp.device)
        self.model = model.eval().to(self.device)

    def _forward(self, images: list[np.ndarray]):
        """One window: images (S of them, H x W x 3 uint8, first = reference camera).
        Returns depth (S, h, w), conf (S, h, w), T_cam_world (S, 4, 4) at network size."""
        torch = self._torch
        h0, w0 = images[0].shape[:2]
        w, h = network_size(w0, h0, self.params.vggt.resolution)
        batch = np.stack([cv2.resize(im, (w, h), interpolation=cv2.INTER_AREA if w < w0 else cv2.INTER_LINEAR)
                          for im in images])
        x = torch.from_numpy(batch).to(self.device).permute(0, 3, 1, 2).float().div_(255.0)[None]
        with torch.inference_mode():
            if self.device.type == "cuda":
                with torch.autocast("cuda", dtype=torch.bfloat16):
                    out = self.model(x)
            else:
                out = self.model(x)
            extri, _ = self._decode_pose(out["pose_enc"].float(), (h, w))
        depth = out["depth"].float()[0, ..., 0].cpu().numpy()
        conf = out["depth_conf"].float()[0].cpu().numpy()
        E = np.zeros((len(images), 4, 4))
        E[:, :3, :] = np.asarray(extri[0].cpu().numpy(), dtype=np.float64)
        E[:, 3, 3] = 1.0
        # re-express in the first image's camera even if a model's world drifts from it
        E = E @ np.linalg.inv(E[0])
        return depth, conf, E

    def __call__(self, episode, rig, frames, frame_indices=None) -> DepthResult:
        cams = list(rig.cameras)
        T = len(frames[cams[0]])
        idx = list(frame_indices) if frame_indices is not None else list(range(T))
        win = max(1, self.params.vggt.frames_per_window)
        sizes = [(rig.cameras[c].width, rig.cameras[c].height) for c in cams]
        depth = np.zeros((len(cams), T) + sizes[0][::-1], np.float32)
        conf = np.zeros_like(depth)
        T_cw = np.tile(np.eye(4), (len(cams), T, 1, 1))
        groups = np.zeros(T, np.int64)
        for g, t0 in enumerate(range(0, T, win)):
            steps = list(range(t0, min(T, t0 + win)))
            images = [frames[c][t] for t in steps for c in cams]  # time-major, reference first
            d, cf, E = self._forward(images)
            bad = ~np.isfinite(d).all(axis=(1, 2))
            if bad.any():
                k = int(np.flatnonzero(bad)[0])
                raise DepthError(f"episode {episode.dir}: view {cams[k % len(cams)]}, frame "
                                 f"{idx[steps[k // len(cams)]]}: VGGT returned NaN depth; check the images "
                                 "and the checkpoint")
            for k, (t, ci) in enumerate((t, ci) for t in steps for ci in range(len(cams))):
                w, h = sizes[ci]
                # linear is fine for resampling a smooth network output; nearest would alias
                depth[ci, t] = cv2.resize(d[k], (w, h), interpolation=cv2.INTER_LINEAR)
                conf[ci, t] = cv2.resize(cf[k], (w, h), interpolation=cv2.INTER_LINEAR)
                T_cw[ci, t] = E[k]
            groups[steps] = g
        keep = conf >= self.params.vggt.min_confidence
        depth = np.where(keep & (depth > 0), depth, 0).astype(np.float32)
        conf = np.where(depth > 0, conf, 0).astype(np.float32)
        return DepthResult(depth, conf, cams, up_to_scale=True, T_cam_world_pred=T_cw,
                           scale_groups=groups, info={"network_size": list(network_size(*sizes[0], self.params.vggt.resolution))})
