"""grounded_sam2 end to end with tiny randomly initialised models saved to a tmp folder.

Random weights give garbage masks, so this checks the contract (shapes, labels, names, lost
frames, errors), not quality. The tiny configs follow FACTS.md: BertTokenizerFast needs a
vocab dict, GroundingDINO needs decoder_layers >= 2 and few feature levels on tiny images,
SAM2's memory encoder output must be 64 channels and the hidden size a larger multiple of 64
(with hidden == 64 the object pointers stay 3-D and torch.cat fails during propagation).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

torch = pytest.importorskip("torch")
transformers = pytest.importorskip("transformers")

from pipeline.formats import Episode, Prompts, Rig  # noqa: E402
from pipeline.geometry.camera import PinholeCamera  # noqa: E402
from pipeline.masks.backends import MaskError, make_segmenter, segment_episode  # noqa: E402
from pipeline.masks.config import GroundedSam2Params, MaskParams  # noqa: E402
from pipeline.masks.grounded_sam2 import caption_and_spans  # noqa: E402

H, W, T = 48, 64, 4
WORDS = ["[PAD]", "[UNK]", "[CLS]", "[SEP]", "[MASK]", ".", "red", "cup", "brown", "box"]


def make_rig(width: int, height: int) -> Rig:
    """Two cameras 20 cm apart (the geometry does not matter to masks)."""
    cams = {}
    for i, name in enumerate(["cam0", "cam1"]):
        T = np.eye(4)
        T[0, 3] = -0.1 + 0.2 * i
        cams[name] = PinholeCamera.from_fovy(50.0, width, height, T_world_cam=T)
    return Rig(cameras=cams)


def _tiny_gdino(folder: Path) -> None:
    from transformers import BertTokenizerFast, GroundingDinoConfig, GroundingDinoForObjectDetection

    torch.manual_seed(0)
    cfg = GroundingDinoConfig(
        backbone_config=dict(model_type="swin", image_size=64, patch_size=4, embed_dim=16,
                             depths=[1, 1, 1], num_heads=[1, 1, 1], window_size=4, out_indices=[2, 3]),
        text_config=dict(model_type="bert", vocab_size=len(WORDS), hidden_size=32, num_hidden_layers=1,
                         num_attention_heads=2, intermediate_size=64, max_position_embeddings=64),
        d_model=32, encoder_layers=1, decoder_layers=2, encoder_ffn_dim=64, decoder_ffn_dim=64,
        encoder_attention_heads=2, decoder_attention_heads=2, num_queries=10,
        num_feature_levels=2, encoder_n_points=2, decoder_n_points=2, max_text_len=32)
    GroundingDinoForObjectDetection(cfg).save_pretrained(folder)
    BertTokenizerFast(vocab={w: i for i, w in enumerate(WORDS)}, do_lower_case=True).save_pretrained(folder)
    (folder / "preprocessor_config.json").write_text(json.dumps({
        "image_processor_type": "GroundingDinoImageProcessor", "do_resize": True,
        "size": {"shortest_edge": 64, "longest_edge": 96}, "do_normalize": True,
        "image_mean": [0.485, 0.456, 0.406], "image_std": [0.229, 0.224, 0.225],
        "do_rescale": True, "rescale_factor": 1 / 255, "do_pad": True}))


def _tiny_sam2(folder: Path) -> None:
    from transformers import Sam2VideoConfig, Sam2VideoModel

    torch.manual_seed(0)
    S, hidden = 64, 128
    cfg = Sam2VideoConfig(
        vision_config=dict(
            model_type="sam2_vision_model",
            backbone_config=dict(model_type="sam2_hiera_det_model", hidden_size=16, image_size=[S, S],
                                 blocks_per_stage=[1, 1, 2, 1], embed_dim_per_stage=[16, 32, 64, 128],
                                 num_attention_heads_per_stage=[1, 1, 1, 1], window_size_per_stage=[4, 4, 2, 1],
                                 global_attention_blocks=[3], window_positional_embedding_background_size=[2, 2]),
            backbone_channel_list=[128, 64, 32, 16],
            backbone_feature_sizes=[[S // 4, S // 4], [S // 8, S // 8], [S // 16, S // 16]],
            fpn_hidden_size=hidden),
        prompt_encoder_config=dict(hidden_size=hidden, image_size=S, patch_size=16),
        mask_decoder_config=dict(hidden_size=hidden, mlp_dim=64, num_attention_heads=2, iou_head_hidden_dim=32),
        image_size=S, memory_attention_hidden_size=hidden, memory_attention_num_layers=1,
        memory_attention_feed_forward_hidden_size=64, memory_attention_rope_feat_sizes=[S // 16, S // 16],
        memory_encoder_hidden_size=hidden, memory_encoder_output_channels=64,
        mask_downsampler_embed_dim=hidden, memory_fuser_embed_dim=hidden,
        memory_fuser_intermediate_dim=64, num_maskmem=3)
    Sam2VideoModel(cfg).save_pretrained(folder)


@pytest.fixture(scope="module")
def model_folders(tmp_path_factory) -> tuple[Path, Path]:
    root = tmp_path_factory.mktemp("models")
    _tiny_gdino(root / "gdino")
    _tiny_sam2(root / "sam2")
    return root / "gdino", root / "sam2"


def _params(folders, box_threshold=0.0, text_threshold=0.0) -> MaskParams:
    return MaskParams(backend="grounded_sam2", grounded_sam2=GroundedSam2Params(
        gdino_model=str(folders[0]), sam2_model=str(folders[1]),
        box_threshold=box_threshold, text_threshold=text_threshold))


def _frames(seed: int = 0) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    return {c: rng.integers(0, 256, (T, H, W, 3), dtype=np.uint8) for c in ("cam0", "cam1")}


def test_caption_spans():
    caption, spans = caption_and_spans(["Red cup", "brown box"])
    assert caption == "red cup. brown box."
    assert [caption[a:b] for a, b in spans] == ["red cup", "brown box"]


def test_whole_path_with_tiny_models(model_folders, tmp_path):
    params = _params(model_folders)
    seg = make_segmenter(params)
    ep = Episode(tmp_path / "toy", "000000")
    result = segment_episode(params, ep, make_rig(W, H), _frames(), Prompts("red cup", ("brown box",)), seg)
    assert result.labels.shape == (2, T, H, W) and result.labels.dtype == np.uint8
    assert set(np.unique(result.labels)) <= {0, 1, 2}
    assert result.label_names == ["background", "red cup", "brown box"]
    for cam in ("cam0", "cam1"):
        assert set(result.lost[cam]) == {"red cup", "brown box"}
        assert all(1 <= t < T for frames in result.lost[cam].values() for t in frames)
        assert set(result.info["box_scores"][cam]) == {"red cup", "brown box"}


def test_no_box_on_the_first_frame_names_episode_view_and_prompt(model_folders, tmp_path):
    params = _params(model_folders, box_threshold=1.0)  # sigmoid scores never exceed 1
    ep = Episode(tmp_path / "toy", "000007")
    with pytest.raises(MaskError, match=r"000007: view cam0, frame 0: .*'red cup'.*box_threshold"):
        segment_episode(params, ep, make_rig(W, H), _frames(), Prompts("red cup", ("brown box",)))


def test_missing_model_folders_say_which_param_and_what_to_put_there(model_folders, tmp_path):
    params = MaskParams(backend="grounded_sam2", grounded_sam2=GroundedSam2Params(
        gdino_model=str(tmp_path / "nowhere"), sam2_model=str(model_folders[1])))
    with pytest.raises(MaskError, match=r"masks\.grounded_sam2\.gdino_model .*nowhere.*grounding-dino"):
        make_segmenter(params)
    params = MaskParams(backend="grounded_sam2", grounded_sam2=GroundedSam2Params(
        gdino_model=str(model_folders[0]), sam2_model=str(tmp_path / "nowhere")))
    with pytest.raises(MaskError, match=r"masks\.grounded_sam2\.sam2_model .*sam2"):
        make_segmenter(params)


def _pixel_boxes(pred: np.ndarray) -> np.ndarray:
    """(queries, 4) cx, cy, w, h in 0..1 to x0, y0, x1, y1 pixels, clipped to the image."""
    cx, cy, w, h = pred.T
    boxes = np.stack([(cx - w / 2) * W, (cy - h / 2) * H, (cx + w / 2) * W, (cy + h / 2) * H], axis=1)
    return np.clip(boxes, 0, [W - 1, H - 1, W - 1, H - 1])


@pytest.mark.parametrize("place, axis, pick", [("left", 0, np.argmin), ("right", 0, np.argmax),
                                               ("back", 1, np.argmin), ("front", 1, np.argmax)])
def test_a_place_word_picks_the_box_at_its_place(model_folders, place, axis, pick):
    """Look-alikes: with thresholds 0 every query takes the phrase, so a place word must pick the
    query box furthest that way (image columns for left/right, rows for back/front), not the
    best-scoring one."""
    seg = make_segmenter(_params(model_folders))
    predicted = []
    hook = seg.detector.register_forward_hook(lambda m, i, out: predicted.append(out.pred_boxes[0].numpy().copy()))
    image = _frames()["cam0"][0]
    try:
        (placed, _), = seg.detect(image, [f"{place} red cup"])
    finally:
        hook.remove()
    expected = int(pick(predicted[0][:, axis]))
    assert np.allclose(placed, _pixel_boxes(predicted[0])[expected], atol=1e-4)
