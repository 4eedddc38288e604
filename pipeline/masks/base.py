"""The mask backends' base types: the Protocol, the result every backend returns, its checks.

A segmenter turns one episode's synchronized RGB frames and its text prompts into a label image
per camera and frame: (camera, T, H, W) uint8, 0 background, 1 manipulated, 2.. context in
prompt order. It also says, per camera, in which frames an object it had found was lost (fully
occluded, out of view, or no longer matched): those frames carry no label for that object and
are counted in the metrics, never silently filled in. Every backend module imports this one,
never the registry (pipeline.masks.backends) or another backend.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from pipeline.formats import Episode, Prompts, Rig


class MaskError(ValueError):
    """Masks cannot be produced; the message names the episode, view and prompt at fault."""


@dataclass
class MaskResult:
    labels: np.ndarray  # (camera, T, H, W) uint8
    cameras: list[str]
    label_names: list[str]  # index = label value; [0] = "background"
    # lost[camera][label name] = frames where that object was not found after frame 0
    lost: dict[str, dict[str, list[int]]] = field(default_factory=dict)
    info: dict = field(default_factory=dict)

    def lost_count(self, label: int | None = None) -> int:
        """(camera, frame) pairs in which object `label` (None = any object) was lost."""
        names = self.label_names[1:] if label is None else [self.label_names[label]]
        total = 0
        for per_label in self.lost.values():
            frames: set[int] = set()
            for name in names:
                frames.update(per_label.get(name, []))
            total += len(frames)
        return total


class Segmenter(Protocol):
    def __call__(self, episode: Episode, rig: Rig, frames: dict[str, np.ndarray],
                 prompts: Prompts) -> MaskResult:
        """frames[camera]: (T, H, W, 3) uint8 RGB, every camera of the rig in rig order."""
        ...


def label_names(prompts: Prompts) -> list[str]:
    """Label value -> object name: background, the manipulated object, then the context."""
    return ["background", prompts.manipulated, *prompts.context]


# A place word in a prompt ("front red prism") picks one of several look-alike candidates at
# frame 0: its image centroid's row or column, largest or smallest. "front" is the one nearest
# the cameras (lowest in an image looking down on the table), "back" the farthest.
SPATIAL_WORDS = {"front": (0, 1), "back": (0, -1), "left": (1, -1), "right": (1, 1)}


def place_word(prompt: str) -> str | None:
    """The prompt's place word (SPATIAL_WORDS), None when it names no place."""
    words = [w for w in prompt.lower().replace(",", " ").split() if w in SPATIAL_WORDS]
    if len(words) > 1:
        raise ValueError(f"prompt {prompt!r} names more than one place ({', '.join(words)}); give one "
                         f"of {', '.join(SPATIAL_WORDS)}")
    return words[0] if words else None


def by_place(centres: np.ndarray, place: str) -> int:
    """Index of the (N, 2) image centres (row, col) the place word picks."""
    axis, sign = SPATIAL_WORDS[place]
    return int(np.argmax(sign * np.asarray(centres, float)[:, axis]))


def no_object_error(episode: Episode, camera: str, prompt: str, how: str) -> MaskError:
    return MaskError(
        f"episode {episode.dir}: view {camera}, frame 0: no object matches the prompt "
        f"'{prompt}' ({how}); check the prompt in meta.json, the lighting, or choose "
        "another masks.backend")


def check_masks(result: MaskResult, episode: Episode, rig: Rig, n_frames: int) -> None:
    """Reject a result no later stage could use, naming episode and view."""
    first = rig.cameras[rig.camera_names[0]]
    expected = (len(rig.cameras), n_frames, first.height, first.width)
    if result.labels.shape != expected or result.labels.dtype != np.uint8:
        raise MaskError(f"episode {episode.dir}: labels have shape {result.labels.shape} "
                        f"{result.labels.dtype}, expected uint8 (camera, T, H, W) = {expected}")
    if result.labels.max(initial=0) >= len(result.label_names):
        raise MaskError(f"episode {episode.dir}: label {int(result.labels.max())} has no name "
                        f"(names: {result.label_names})")
