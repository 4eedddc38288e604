"""`masks.backend: grounded_sam2`: GroundingDINO boxes on the first frame, SAM2 video propagation.

Per view: the prompts become one GroundingDINO caption ("red cup. brown box."); each prompt
takes the query box that scores highest on that prompt's own tokens (above the box and text
thresholds), so two objects never share a box by accident; a prompt with a place word ("front
red prism", pipeline.masks.base.SPATIAL_WORDS) takes, of its boxes over both thresholds, the one
at that place. The boxes prompt SAM2's video
predictor on frame 0 (a box is SAM2's point labels 2 and 3 at its corners) and SAM2 carries
every object through the view, frame by frame, with its memory. A frame where SAM2's
object score says "not present", or whose mask is empty, counts as lost for that object.

Both models load from local folders with `from_pretrained` (no downloads here). Two traps of
transformers 5 are handled (FACTS.md): Sam2VideoProcessor needs torchvision, so frames are
resized and ImageNet-normalised here and the inference session is built directly; and the
GroundingDINO post-processing is done here per prompt instead of by decoded text labels.
torch and transformers are imported lazily, so other backends never pay for them.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from pipeline.formats import Episode, Prompts, Rig
from pipeline.masks.base import MaskError, MaskResult, by_place, label_names, no_object_error, place_word
from pipeline.masks.config import GroundedSam2Params, MaskParams

_IMAGENET_MEAN = (0.485, 0.456, 0.406)
_IMAGENET_STD = (0.229, 0.224, 0.225)


def _require_folder(path: str, param: str, what: str) -> Path:
    folder = Path(path).expanduser()
    if not (folder / "config.json").is_file():
        raise MaskError(
            f"masks.backend=grounded_sam2: {param} = '{path}' is not a model folder (no "
            f"config.json there). Put {what} in that folder (config.json + model.safetensors, "
            "as written by save_pretrained / `huggingface-cli download`), or set "
            f"{param} to where it is.")
    return folder


def caption_and_spans(phrases: list[str]) -> tuple[str, list[tuple[int, int]]]:
    """GroundingDINO caption "a. b." and each phrase's character span inside it."""
    caption, spans = "", []
    for p in phrases:
        start = len(caption)
        caption += p.lower().strip()
        spans.append((start, len(caption)))
        caption += ". "
    return caption.strip(), spans


def check_model_folders(g: GroundedSam2Params) -> tuple[Path, Path]:
    """Both model folders, or a MaskError naming the param and what belongs there."""
    gdino_dir = _require_folder(g.gdino_model, "masks.grounded_sam2.gdino_model",
                                "GroundingDINO (e.g. IDEA-Research/grounding-dino-tiny, "
                                "with its tokenizer and preprocessor_config.json)")
    sam2_dir = _require_folder(g.sam2_model, "masks.grounded_sam2.sam2_model",
                               "SAM2 for video (e.g. facebook/sam2.1-hiera-tiny)")
    return gdino_dir, sam2_dir


class GroundedSam2Segmenter:
    def __init__(self, params: MaskParams):
        self.p = params.grounded_sam2
        gdino_dir, sam2_dir = check_model_folders(self.p)
        try:
            import torch
            from transformers import (AutoImageProcessor, AutoTokenizer,
                                      GroundingDinoForObjectDetection, Sam2VideoModel)
        except ImportError as e:
            raise MaskError(f"masks.backend=grounded_sam2 needs torch and transformers>=4.56 "
                            f"(pip install 'transformers>=4.56' torch==2.13.0): {e}") from None
        self.torch = torch
        self.device = torch.device(self.p.device)
        self.tokenizer = AutoTokenizer.from_pretrained(gdino_dir)
        self.image_processor = AutoImageProcessor.from_pretrained(gdino_dir)
        self.detector = GroundingDinoForObjectDetection.from_pretrained(gdino_dir).to(self.device).eval()
        self.sam2 = Sam2VideoModel.from_pretrained(sam2_dir).to(self.device).eval()
        self.sam2_size = int(self.sam2.config.image_size)

    # ------------------------------------------------------------------ detection

    def detect(self, image: np.ndarray, phrases: list[str]) -> list[tuple[np.ndarray, float] | None]:
        """Per phrase: (box x0, y0, x1, y1 in pixels, score) on `image`, or None if not found."""
        torch = self.torch
        caption, spans = caption_and_spans(phrases)
        enc = self.tokenizer([caption], return_tensors="pt", return_offsets_mapping=True)
        offsets = enc.pop("offset_mapping")[0].tolist()
        pixels = self.image_processor(images=[image], return_tensors="pt")
        inputs = {k: v.to(self.device) for k, v in {**enc, **pixels}.items()}
        with torch.inference_mode():
            out = self.detector(**inputs)
        n_tok = enc["input_ids"].shape[1]
        probs = torch.sigmoid(out.logits[0, :, :n_tok]).float().cpu().numpy()  # (queries, tokens)
        box_scores = probs.max(axis=1)
        boxes = out.pred_boxes[0].float().cpu().numpy()  # (queries, 4) cx, cy, w, h in 0..1
        H, W = image.shape[:2]
        found: list[tuple[np.ndarray, float] | None] = []
        for a, b in spans:
            toks = [i for i, (s, e) in enumerate(offsets) if e > s and s >= a and e <= b]
            if not toks:
                found.append(None)
                continue
            phrase_scores = probs[:, toks].max(axis=1)
            ok = (box_scores > self.p.box_threshold) & (phrase_scores > self.p.text_threshold)
            if not ok.any():
                found.append(None)
                continue
            q = int(np.argmax(np.where(ok, phrase_scores, -1.0)))
            place = place_word(phrases[len(found)])
            if place is not None:  # look-alikes: of the boxes the phrase takes, the one at its place
                qs = np.flatnonzero(ok)
                q = int(qs[by_place(boxes[qs][:, [1, 0]], place)])
            cx, cy, w, h = boxes[q]
            box = np.array([(cx - w / 2) * W, (cy - h / 2) * H, (cx + w / 2) * W, (cy + h / 2) * H])
            box = np.clip(box, 0, [W - 1, H - 1, W - 1, H - 1])
            found.append((box, float(phrase_scores[q])))
        return found

    # ------------------------------------------------------------------ propagation

    def _sam2_pixels(self, frame: np.ndarray):
        torch = self.torch
        x = torch.from_numpy(np.ascontiguousarray(frame)).permute(2, 0, 1)[None].float() / 255.0
        x = torch.nn.functional.interpolate(x, size=(self.sam2_size, self.sam2_size),
                                            mode="bilinear", align_corners=False)
        mean = torch.tensor(_IMAGENET_MEAN).view(1, 3, 1, 1)
        std = torch.tensor(_IMAGENET_STD).view(1, 3, 1, 1)
        return ((x - mean) / std)[0].to(self.device)

    def propagate(self, video: np.ndarray, boxes: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
        """SAM2 over the whole view from first-frame boxes: masks (n_obj, T, H, W) bool and
        object present flags (n_obj, T) bool."""
        torch = self.torch
        from transformers.models.sam2_video.modeling_sam2_video import Sam2VideoInferenceSession

        T, H, W = video.shape[:3]
        session = Sam2VideoInferenceSession(
            video_height=H, video_width=W, inference_device=self.device,
            inference_state_device=self.device, video_storage_device=self.device,
            dtype=torch.float32)
        scale = torch.tensor([self.sam2_size / W, self.sam2_size / H])
        ids = list(range(1, len(boxes) + 1))
        for obj_id, box in zip(ids, boxes):
            corners = torch.tensor(box, dtype=torch.float32).view(2, 2) * scale
            session.add_point_inputs(session.obj_id_to_idx(obj_id), 0, {
                "point_coords": corners.view(1, 1, 2, 2),
                "point_labels": torch.tensor([[[2, 3]]], dtype=torch.int32)})
        session.obj_with_new_inputs = list(ids)
        masks = np.zeros((len(boxes), T, H, W), dtype=bool)
        present = np.zeros((len(boxes), T), dtype=bool)
        with torch.inference_mode():
            for t in range(T):
                out = self.sam2(inference_session=session, frame_idx=t, frame=self._sam2_pixels(video[t]))
                logits = torch.nn.functional.interpolate(out.pred_masks.float(), size=(H, W),
                                                         mode="bilinear", align_corners=False)
                masks[:, t] = (logits[:, 0] > self.p.mask_threshold).cpu().numpy()
                present[:, t] = (out.object_score_logits.reshape(len(boxes), -1)[:, 0] > 0).cpu().numpy()
                # frames already encoded into memory are not needed again: free their pixels
                session.processed_frames.pop(t - 1, None)
        return masks, present & masks.any(axis=(2, 3))

    # ------------------------------------------------------------------ segmenter

    def __call__(self, episode: Episode, rig: Rig, frames: dict[str, np.ndarray],
                 prompts: Prompts) -> MaskResult:
        names = label_names(prompts)
        phrases = names[1:]
        cams = rig.camera_names
        labels = np.zeros((len(cams), *frames[cams[0]].shape[:3]), dtype=np.uint8)
        lost: dict[str, dict[str, list[int]]] = {}
        scores: dict[str, dict[str, float]] = {}
        for c, cam in enumerate(cams):
            video = frames[cam]
            detections = self.detect(video[0], phrases)
            for phrase, det in zip(phrases, detections):
                if det is None:
                    raise no_object_error(
                        episode, cam, phrase,
                        f"GroundingDINO found no box above box_threshold={self.p.box_threshold} "
                        f"and text_threshold={self.p.text_threshold}")
            masks, present = self.propagate(video, [d[0] for d in detections])
            for k in reversed(range(len(phrases))):  # label 1 is written last: it wins overlaps
                labels[c][masks[k] & present[k][:, None, None]] = k + 1
            lost[cam] = {p: (np.flatnonzero(~present[k][1:]) + 1).tolist()
                         for k, p in enumerate(phrases)}
            scores[cam] = {p: d[1] for p, d in zip(phrases, detections)}
        return MaskResult(labels, list(cams), names, lost, {"box_scores": scores})
