"""Classical masks on synthetic frames with known labels; truth backend; metrics; bad input."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from pipeline.formats import Episode, Prompts, Rig
from pipeline.geometry.camera import PinholeCamera
from pipeline.masks.backends import MaskError, TruthMasks, label_names, make_segmenter, segment_episode
from pipeline.masks.classical import colour_words
from pipeline.masks.config import MaskParams
from pipeline.masks.metrics import iou_per_label, mask_metrics
from pipeline.store import write_zarr

H, W, T = 48, 64, 12
WOOD = (158, 133, 102)  # the simulator's table colour (sim/scenes.py), low saturation
RED = (199, 18, 15)
BROWN = (143, 94, 51)
SKIN = (205, 160, 135)
OCCLUDED = (5, 6)  # frames where the hand covers the cup completely



def make_rig(width: int, height: int) -> Rig:
    """Two cameras 20 cm apart (the geometry does not matter to masks)."""
    cams = {}
    for i, name in enumerate(["cam0", "cam1"]):
        T = np.eye(4)
        T[0, 3] = -0.1 + 0.2 * i
        cams[name] = PinholeCamera.from_fovy(50.0, width, height, T_world_cam=T)
    return Rig(cameras=cams)

def synthetic_scene(seed: int = 0):
    """A red disc moving right, a static brown box, a skin-coloured hand that passes over the
    disc and hides it completely in OCCLUDED frames. Returns (frames, truth labels)."""
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:H, 0:W]
    frames = np.empty((T, H, W, 3), np.uint8)
    labels = np.zeros((T, H, W), np.uint8)
    for t in range(T):
        img = np.empty((H, W, 3), np.float32)
        img[:] = WOOD
        img += rng.normal(0, 4, img.shape)  # texture + sensor noise
        box = (yy >= 28) & (yy < 44) & (xx >= 40) & (xx < 60)
        cup = (yy - 18) ** 2 + (xx - (10 + 2 * t)) ** 2 <= 7 ** 2
        img[box] = BROWN
        img[cup] = RED
        shade = 0.75 + 0.25 * (xx - xx.min()) / W  # lit from the right: V varies over objects
        img *= shade[..., None]
        lab = np.zeros((H, W), np.uint8)
        lab[box], lab[cup] = 2, 1
        if t in OCCLUDED:
            hand = (yy >= 8) & (yy < 30) & (np.abs(xx - (10 + 2 * t)) <= 10)
        else:
            hand = (yy >= 8) & (yy < 22) & (np.abs(xx - (14 + 2 * t)) <= 3)  # fingers over a part
        img[hand] = SKIN
        lab[hand] = 0
        frames[t] = np.clip(img, 0, 255).astype(np.uint8)
        labels[t] = lab
    return frames, labels


def _episode(tmp_path: Path) -> Episode:
    return Episode(tmp_path / "toy", "000000")


def _two_views(seed: int = 0):
    f0, l0 = synthetic_scene(seed)
    f1, l1 = synthetic_scene(seed + 1)
    return {"cam0": f0, "cam1": f1}, np.stack([l0, l1])


def test_colour_words_come_from_the_table():
    table = MaskParams().classical.colours
    assert colour_words("Red cup", table) == ["red"]
    assert colour_words("brown cardboard box", table) == ["brown"]
    assert colour_words("wooden coaster", table) == []


def test_classical_finds_both_objects_and_flags_the_occlusion(tmp_path):
    frames, truth = _two_views()
    prompts = Prompts("red cup", ("brown box",))
    result = segment_episode(MaskParams(), _episode(tmp_path), make_rig(W, H), frames, prompts)
    assert result.labels.shape == (2, T, H, W) and result.labels.dtype == np.uint8
    assert result.label_names == ["background", "red cup", "brown box"]
    ious = iou_per_label(result.labels, truth, 3)
    assert ious[1] >= 0.9 and ious[2] >= 0.9, ious
    for cam in ("cam0", "cam1"):
        assert result.lost[cam]["red cup"] == list(OCCLUDED)
        assert result.lost[cam]["brown box"] == []
    assert result.lost_count(1) == 2 * len(OCCLUDED)
    # after the hand leaves, the track is picked up again
    assert (result.labels[:, OCCLUDED[-1] + 1] == 1).any(axis=(1, 2)).all()


def test_same_colour_elsewhere_does_not_steal_the_track(tmp_path):
    frames, truth = _two_views()
    for f in frames.values():
        f[:, 40:46, 2:8] = RED  # a second red thing, far from the cup, appears ...
        f[:4, 40:46, 2:8] = WOOD  # ... only after the first frames
    result = segment_episode(MaskParams(), _episode(tmp_path), make_rig(W, H), frames,
                             Prompts("red cup", ("brown box",)))
    assert not (result.labels[:, :, 40:46, 2:8] == 1).any()


def test_background_subtraction_when_the_prompt_has_no_colour(tmp_path):
    frames, truth = _two_views()
    prompts = Prompts("the cup", ("brown box",))
    result = segment_episode(MaskParams(), _episode(tmp_path), make_rig(W, H), frames, prompts)
    assert result.info["colour_words"] == {"the cup": [], "brown box": ["brown"]}
    cup = truth == 1
    recall = ((result.labels == 1) & cup).sum() / cup.sum()
    assert recall > 0.8  # a fallback: it finds what moves (the hand next to the cup too)
    assert iou_per_label(result.labels, truth, 3)[2] >= 0.9  # the box still goes by colour


def test_missing_object_names_episode_view_and_prompt(tmp_path):
    frames, _ = _two_views()
    ep = _episode(tmp_path)
    with pytest.raises(MaskError, match=r"view cam0, frame 0: .*'blue bowl'") as e:
        segment_episode(MaskParams(), ep, make_rig(W, H), frames, Prompts("red cup", ("blue bowl",)))
    assert str(ep.dir) in str(e.value)


def test_truth_backend_and_metrics(tmp_path):
    frames, truth = _two_views()
    ep = _episode(tmp_path)
    seg = truth.copy()
    seg[:, :, 0, 0] = 7  # a distractor label past the prompts: background to every backend
    write_zarr(ep.truth_path, {"segmentation": seg}, attrs={"cameras": ["cam0", "cam1"]})
    params = MaskParams(backend="truth")
    rig = make_rig(W, H)
    prompts = Prompts("red cup", ("brown box",))
    result = segment_episode(params, ep, rig, frames, prompts, segmenter=TruthMasks(params))
    assert result.labels.max() == 2 and result.lost["cam0"]["red cup"] == list(OCCLUDED)
    m = mask_metrics(result, ep, rig)
    assert m["iou_manipulated"] == pytest.approx(1.0) and m["iou_context"] == pytest.approx(1.0)
    assert m["lost_frames"] == 2 * len(OCCLUDED)
    classical = segment_episode(MaskParams(), ep, rig, frames, prompts)
    m = mask_metrics(classical, ep, rig)
    assert 0.9 <= m["iou_manipulated"] < 1.0


def test_metrics_without_truth_are_none(tmp_path):
    frames, _ = _two_views()
    ep = _episode(tmp_path)
    result = make_segmenter(MaskParams())(ep, make_rig(W, H), frames, Prompts("red cup", ("brown box",)))
    m = mask_metrics(result, ep, make_rig(W, H))
    assert m["iou_manipulated"] is None and m["iou_context"] is None
    assert label_names(Prompts("a", ("b", "c"))) == ["background", "a", "b", "c"]


def test_truth_backend_refuses_recorded_episodes(tmp_path):
    frames, _ = _two_views()
    with pytest.raises(MaskError, match="truth"):
        TruthMasks(MaskParams(backend="truth"))(_episode(tmp_path), make_rig(W, H), frames,
                                                Prompts("red cup"))


def _lookalikes(gap_px: int) -> np.ndarray:
    """(T, H, W, 3) frames: two red blocks of one size, the lower-left one nearer the camera,
    ``gap_px`` apart in x; the lower one moves up and right over the frames."""
    frames = np.empty((T, H, W, 3), np.uint8)
    frames[:] = WOOD
    for t in range(T):
        frames[t, 30:38, 10 + t // 2:16 + t // 2] = RED  # front
        frames[t, 14:22, 16 + gap_px:22 + gap_px] = RED  # back
    return frames


@pytest.mark.parametrize("gap_px", [14, 4])
def test_a_place_word_picks_one_of_two_lookalikes_and_keeps_it(tmp_path, gap_px):
    frames = _lookalikes(gap_px)
    prompts = Prompts("front red prism", ("back red prism",))
    result = segment_episode(MaskParams(), _episode(tmp_path), make_rig(W, H), {"cam0": frames, "cam1": frames},
                             prompts)
    lab = result.labels[0]
    for t in range(T):
        assert (lab[t, 31:37, 11 + t // 2:15 + t // 2] == 1).all()  # the front block (inside its rounded corners)
        assert (lab[t, 15:21, 17 + gap_px:21 + gap_px] == 2).all()  # the back one: never a piece of the front
    assert not result.lost["cam0"]["front red prism"] and not result.lost["cam0"]["back red prism"]


def test_the_moving_lookalike_crosses_in_front_of_the_other_and_keeps_its_track(tmp_path):
    """The manipulated block rises through the image past the still one (touching, then in
    front of it, then clear above it): neither track takes the other's block."""
    frames = np.empty((T, H, W, 3), np.uint8)
    frames[:] = WOOD
    tops = [36 - 3 * t for t in range(T)]  # the front block's top row: 36 -> 3
    for t, top in enumerate(tops):
        frames[t, 18:26, 28:36] = RED  # the back block, still
        frames[t, top:top + 8, 26:34] = RED  # the front one, drawn over it where they cross
    prompts = Prompts("front red prism", ("back red prism",))
    lab = segment_episode(MaskParams(), _episode(tmp_path), make_rig(W, H), {"cam0": frames, "cam1": frames},
                          prompts).labels[0]
    for t, top in enumerate(tops):
        front = np.zeros((H, W), bool)
        front[top:top + 8, 26:34] = True
        back = np.zeros((H, W), bool)
        back[18:26, 28:36] = True
        assert not (lab[t][back & ~front] == 1).any(), t  # never the still block's visible pixels
        if top + 8 <= 18 or top >= 26:  # apart: each block its own, whole (inside rounded corners)
            assert (lab[t, top + 1:top + 7, 27:33] == 1).all(), t
            assert (lab[t, 19:25, 29:35] == 2).all(), t


def test_place_words():
    from pipeline.masks.base import by_place, place_word

    assert place_word("front red prism") == "front" and place_word("red cup") is None
    with pytest.raises(ValueError, match="more than one place"):
        place_word("front left red prism")
    centres = np.array([[30.0, 10.0], [12.0, 40.0]])  # (row, col)
    assert [by_place(centres, w) for w in ("front", "back", "left", "right")] == [0, 1, 0, 1]
