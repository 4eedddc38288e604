"""Classical masks without learned weights: colour words -> HSV ranges, morphology, tracking.

Per view: every frame is thresholded with the HSV ranges of the colour word(s) in each prompt
("red cup" -> red); where two prompted colours overlap, the pixel goes to the nearer colour
prototype. Morphology removes specks and fills highlights; connected components are the
candidates. Frame 0 picks the largest candidate clear of the image border (walls and the
floor touch it); every later frame keeps the candidate that continues the previous mask,
grown by a margin, plus its pieces, so a same-coloured object elsewhere never steals the
track and an occluding hand that splits the object into pieces keeps all pieces. A frame
where too little is left (the hand covers the object, or it left the view) is flagged as lost
and left empty; the search area then grows around the last good mask until the object is back.

Prompts without a colour word fall back to background subtraction (difference from the
per-pixel temporal median): that finds objects that move during the episode, not static ones.
"""

from __future__ import annotations

import re

import cv2
import numpy as np

from pipeline.formats import Episode, Prompts, Rig
from pipeline.masks.base import MaskResult, by_place, label_names, no_object_error, place_word
from pipeline.masks.config import ClassicalParams, HsvRange, MaskParams


def colour_words(prompt: str, table: dict) -> list[str]:
    """Colour words of `prompt` that the colour table knows, in prompt order."""
    words = re.findall(r"[a-z]+", prompt.lower())
    return [w for w in dict.fromkeys(words) if w in table]


def _disk(radius: int) -> np.ndarray:
    return cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * radius + 1, 2 * radius + 1))


def hsv_video(video: np.ndarray, blur_px: int) -> np.ndarray:
    """(T, H, W, 3) RGB uint8 -> HSV uint8 (OpenCV ranges), median-blurred first."""
    out = np.empty_like(video)
    for t, frame in enumerate(video):
        if blur_px > 0:
            frame = cv2.medianBlur(np.ascontiguousarray(frame), 2 * blur_px + 1)
        out[t] = cv2.cvtColor(np.ascontiguousarray(frame), cv2.COLOR_RGB2HSV)
    return out


def in_ranges(hsv: np.ndarray, ranges: list[HsvRange]) -> np.ndarray:
    """Boolean mask (...,) of pixels inside any of the HSV boxes (hue may wrap)."""
    flat = np.ascontiguousarray(hsv.reshape(-1, hsv.shape[-2], 3))  # cv2 wants one 2-D image
    out = np.zeros(flat.shape[:2], dtype=np.uint8)
    for r in ranges:
        lo, hi = r.h
        hues = [(lo, hi)] if lo <= hi else [(lo, 179), (0, hi)]
        for a, b in hues:
            out |= cv2.inRange(flat, (a, r.s[0], r.v[0]), (b, r.s[1], r.v[1]))
    return out.reshape(hsv.shape[:-1]).astype(bool)


def prototype_distance(hsv: np.ndarray, proto: tuple[int, int, int]) -> np.ndarray:
    """HSV distance with circular hue; hue counts only as far as both colours are saturated."""
    h, s, v = (hsv[..., i].astype(np.float32) for i in range(3))
    dh = np.abs(h - proto[0])
    dh = np.minimum(dh, 180 - dh) * 2.0  # hue spans 0..179, S and V 0..255: rescale
    chroma = np.minimum(s, proto[1]) / 255.0
    return (dh * chroma) ** 2 + (s - proto[1]) ** 2 + (v - proto[2]) ** 2


def colour_candidates(hsv: np.ndarray, colours_per_object: list[list[str]],
                      p: ClassicalParams) -> list[np.ndarray | None]:
    """Per object: (T, H, W) bool pixels of its colour(s), ties between objects resolved by
    the nearer prototype; None for objects without a colour word."""
    cands: list[np.ndarray | None] = []
    first_of: dict[tuple[str, ...], int] = {}  # objects of the same colour words share one candidate
    for i, words in enumerate(colours_per_object):
        if not words:
            cands.append(None)
            continue
        first_of.setdefault(tuple(words), i)
        cands.append(in_ranges(hsv, [r for w in words for r in p.colours[w]]) if first_of[tuple(words)] == i
                      else None)
    coloured = [i for i, c in enumerate(cands) if c is not None]
    if len(coloured) > 1:
        claims = np.stack([cands[i] for i in coloured])
        contested = claims.sum(axis=0) > 1  # only these pixels need a prototype vote
        if contested.any():
            px = hsv[contested]
            dist = np.stack([
                np.min(np.stack([prototype_distance(px, p.prototypes[w]) if w in p.prototypes
                                 else np.full(len(px), np.inf, np.float32)
                                 for w in colours_per_object[i]]), axis=0)
                for i in coloured])
            winner = np.argmin(np.where(claims[:, contested], dist, np.inf), axis=0)
            for k, i in enumerate(coloured):
                c = cands[i]
                c[contested] = winner == k
    # look-alikes ("front red prism", "back red prism"): each tracker picks its own by place
    for i, words in enumerate(colours_per_object):
        if words and first_of[tuple(words)] != i:
            cands[i] = cands[first_of[tuple(words)]].copy()
    return cands


def background_candidates(video: np.ndarray, threshold: int) -> np.ndarray:
    """(T, H, W) bool pixels that differ from the per-pixel temporal median (moving things)."""
    background = np.median(video, axis=0).astype(np.float32)
    diff = np.linalg.norm(video.astype(np.float32) - background, axis=-1)
    return diff > threshold


def clean(mask: np.ndarray, p: ClassicalParams) -> np.ndarray:
    """Opening removes specks, closing fills highlights and thin occluder gaps."""
    m = mask.astype(np.uint8)
    if p.open_px:
        m = cv2.morphologyEx(m, cv2.MORPH_OPEN, _disk(p.open_px))
    if p.close_px:
        m = cv2.morphologyEx(m, cv2.MORPH_CLOSE, _disk(p.close_px))
    return m.astype(bool)


def components(mask: np.ndarray, min_area: int) -> list[np.ndarray]:
    """Connected components (8-connected) at least `min_area` pixels, most object-like first:
    blobs clear of the image border before those touching it (walls, the table's far edge,
    the floor), then larger before smaller."""
    n, lab, stats, _ = cv2.connectedComponentsWithStats(mask.astype(np.uint8), connectivity=8)
    H, W = mask.shape
    keep = [i for i in range(1, n) if stats[i, cv2.CC_STAT_AREA] >= min_area]

    def touches_border(i: int) -> bool:
        x, y, w, h = (stats[i, k] for k in (cv2.CC_STAT_LEFT, cv2.CC_STAT_TOP,
                                              cv2.CC_STAT_WIDTH, cv2.CC_STAT_HEIGHT))
        return x == 0 or y == 0 or x + w == W or y + h == H

    keep.sort(key=lambda i: (touches_border(i), -stats[i, cv2.CC_STAT_AREA]))
    return [lab == i for i in keep]


LOOKALIKE_AREA = 0.3  # a blob this fraction of the largest may be the one a place word names
HOME_MARGIN_PX = 2  # a context look-alike keeps to its frame-0 mask grown by this (claim_lookalikes)


def _on_border(mask: np.ndarray) -> bool:
    return bool(mask[0].any() or mask[-1].any() or mask[:, 0].any() or mask[:, -1].any())


def _centroid(mask: np.ndarray) -> np.ndarray:
    return np.argwhere(mask).mean(axis=0)


def pick_continuation(comps: list[np.ndarray], ref: np.ndarray, near: np.ndarray,
                      p: ClassicalParams, lookalikes: bool = False) -> np.ndarray:
    """The candidate that continues the track: among blobs inside the search area, the one
    overlapping the last mask most (nearest to it when none overlaps, e.g. after a loss),
    plus the pieces next to it (the same object cut in two by an occluder). Other blobs of
    the same colour in the search area are left out; with ``lookalikes`` (a prompt with a
    place word: another object looks the same) so is a piece as large as a look-alike that
    does not overlap the last mask."""
    touching = [c for c in comps if (c & near).any()]
    if not touching:
        return np.zeros_like(ref)
    c_ref = _centroid(ref)
    core = max(touching, key=lambda c: (int((c & ref).sum()), -np.linalg.norm(_centroid(c) - c_ref)))
    around = cv2.dilate(core.astype(np.uint8), _disk(max(p.search_margin_px, 1))).astype(bool)
    mask = core.copy()
    for c in touching:
        if c is not core and (c & around).any() and (c & near).any():
            if lookalikes and not (c & ref).any() and c.sum() >= LOOKALIKE_AREA * core.sum():
                continue
            mask |= c
    return mask


class ObjectTracker:
    """One object in one view, one frame per call: the batch tracker (`track`) and the online
    one (deploy.perception_online) are both this loop.

    `acquire` takes the largest blob clear of the border plus the pieces next to it (an
    occluder can cut the object in two); with a ``place`` (the prompt's place word,
    pipeline.masks.base.SPATIAL_WORDS) it takes, of the blobs clear of the border at least
    ``LOOKALIKE_AREA`` of the largest, the one at that place. `step` keeps the candidate that
    continues the track and returns None for a frame where the object is lost."""

    def __init__(self, p: ClassicalParams, place: str | None = None, static: bool = False) -> None:
        """``static``: a context look-alike, kept to its frame-0 place (``home``, claim_lookalikes)."""
        self.p, self.place, self.static = p, place, static
        self.home: np.ndarray | None = None
        self.ref: np.ndarray | None = None  # the last good mask
        self.first_area = self.last_area = 0
        self.missed = 0  # frames since the object was last seen

    def _near(self, margin: int) -> np.ndarray:
        return cv2.dilate(self.ref.astype(np.uint8), _disk(max(margin, 1))).astype(bool)

    def acquire(self, cand: np.ndarray) -> np.ndarray | None:
        """Start the track on a (H, W) candidate; None when it holds no blob at all."""
        p = self.p
        comps = components(clean(cand, p), p.min_area_px)
        if not comps:
            return None
        big: list[np.ndarray] = []
        if self.place is not None and len(comps) > 1:
            big = [c for c in comps if c.sum() >= LOOKALIKE_AREA * comps[0].sum() and not _on_border(c)]
            if len(big) > 1:
                pick = big[by_place(np.array([_centroid(c) for c in big]), self.place)]
                comps = [pick] + [c for c in comps if c is not pick]
        self.ref = comps[0]
        near = self._near(p.search_margin_px)
        for comp in comps[1:]:
            if (comp & near).any() and not any(comp is b for b in big):  # a look-alike is not a piece
                self.ref = self.ref | comp
        self.first_area = self.last_area = int(self.ref.sum())
        if self.static and self.place is not None:
            self.home = cv2.dilate(self.ref.astype(np.uint8), _disk(HOME_MARGIN_PX)).astype(bool)
        return self.ref

    def step(self, cand: np.ndarray) -> np.ndarray | None:
        """The object's mask in the next frame's (H, W) candidate, or None where it is lost."""
        p = self.p
        margin = min(p.search_margin_px * (1 + self.missed), max(p.reacquire_margin_px, p.search_margin_px))
        mask = pick_continuation(components(clean(cand, p), p.min_area_px), self.ref, self._near(margin), p,
                                 lookalikes=self.place is not None)
        area = int(mask.sum())
        if area > p.max_growth * self.last_area:
            # something of the same colour merged in (hand, neighbour): keep what lies near
            # the object's last extent only
            mask &= self._near(p.search_margin_px)
            area = int(mask.sum())
        # after a loss, a blob must look like the object again before it takes the track
        # over: a small same-coloured thing near where it vanished is not it
        needed = p.reacquire_area_fraction * self.last_area if self.missed else p.lost_area_fraction * self.first_area
        if area < max(needed, p.min_area_px):
            self.missed += 1
            return None
        self.ref, self.last_area, self.missed = mask, area, 0
        return mask


def lookalike_groups(words: list[list[str]], places: list[str | None]) -> list[list[int]]:
    """The objects that look alike (the same colour words, each prompt with a place word), in
    groups of two or more: they are tracked jointly (``claim_lookalikes``)."""
    groups: dict[tuple[str, ...], list[int]] = {}
    for k, (w, place) in enumerate(zip(words, places)):
        if w and place is not None:
            groups.setdefault(tuple(w), []).append(k)
    return [g for g in groups.values() if len(g) > 1]


def claim_lookalikes(cands: list[np.ndarray], trackers: list[ObjectTracker], groups: list[list[int]]) -> list:
    """One frame's (H, W) candidates, split between look-alikes. Their blobs merge wherever two
    touch or cross in the image, and a colour cannot say which pixel is whose; what can is
    that only the manipulated one moves. So each context look-alike keeps to where frame 0
    found it (``ObjectTracker.home``: that mask grown by HOME_MARGIN_PX), and the manipulated
    one gets the rest: crossing in front of a context look-alike it loses the pixels there for
    those frames, and never takes the other's track over."""
    out = list(cands)
    for group in groups:
        homes = {k: trackers[k].home for k in group if trackers[k].home is not None}
        for k in group:
            if k in homes:
                out[k] = cands[k] & homes[k]
            elif homes:
                out[k] = cands[k] & ~np.logical_or.reduce([h for j, h in homes.items() if j != k])
    return out


def track_all(cands: list[np.ndarray | None], p: ClassicalParams, places: list[str | None],
              groups: list[list[int]]) -> list[tuple[np.ndarray, list[int]] | None]:
    """``track`` for every object of a view at once, frame by frame, look-alikes jointly
    (``groups``, ``claim_lookalikes``); None for an object frame 0 has no candidate for (and
    for a None candidate)."""
    trackers = [ObjectTracker(p, place, static=k > 0) for k, place in enumerate(places)]
    first = [None if c is None else trackers[k].acquire(c[0]) for k, c in enumerate(cands)]
    T = next(len(c) for c in cands if c is not None)
    masks = [None if f is None else np.zeros(cands[k].shape, bool) for k, f in enumerate(first)]
    lost: list[list[int]] = [[] for _ in cands]
    live = [k for k, f in enumerate(first) if f is not None]
    for k in live:
        masks[k][0] = first[k]
    for t in range(1, T):
        frame = claim_lookalikes([None if c is None else c[t] for c in cands], trackers, groups)
        for k in live:
            mask = trackers[k].step(frame[k])
            if mask is None:
                lost[k].append(t)
            else:
                masks[k][t] = mask
    return [None if masks[k] is None else (masks[k], lost[k]) for k in range(len(cands))]


def track(cands: np.ndarray, p: ClassicalParams) -> tuple[np.ndarray, list[int]] | None:
    """Follow one object through a view (``track_all`` for one). Returns (T, H, W) masks and
    the lost frames, or None when frame 0 has no candidate at all (the caller names episode,
    view and prompt)."""
    return track_all([cands], p, [None], [])[0]


class ClassicalSegmenter:
    """`masks.backend: classical`; needs no weights (see the module docstring)."""

    def __init__(self, params: MaskParams):
        self.params = params
        self.p = params.classical

    def __call__(self, episode: Episode, rig: Rig, frames: dict[str, np.ndarray],
                 prompts: Prompts) -> MaskResult:
        names = label_names(prompts)
        words = [colour_words(n, self.p.colours) for n in names[1:]]
        cams = rig.camera_names
        first = frames[cams[0]]
        labels = np.zeros((len(cams), *first.shape[:3]), dtype=np.uint8)
        lost: dict[str, dict[str, list[int]]] = {}
        for c, cam in enumerate(cams):
            video = frames[cam]
            cands = colour_candidates(hsv_video(video, self.p.blur_px), words, self.p)
            if any(w == [] for w in words):
                moving = background_candidates(video, self.p.background_threshold)
                claimed = np.zeros_like(moving)
                for cand in cands:
                    if cand is not None:
                        claimed |= cand
                cands = [moving & ~claimed if cand is None else cand for cand in cands]
            lost[cam] = {}
            places = [place_word(n) for n in names[1:]]
            results = track_all(cands, self.p, places, lookalike_groups(words, places))
            # later labels never overwrite earlier ones: the manipulated object wins ties
            for k in reversed(range(len(cands))):
                result = results[k]
                if result is None:
                    how = (f"no pixels of colour {', '.join(words[k])} in "
                           f"{self.p.min_area_px}+ px blobs") if words[k] else (
                           "no colour word in the prompt and nothing moves there "
                           "(background subtraction)")
                    raise no_object_error(episode, cam, names[k + 1], how)
                masks, lost_frames = result
                labels[c][masks] = k + 1
                lost[cam][names[k + 1]] = lost_frames
        info = {"colour_words": {n: w for n, w in zip(names[1:], words)}}
        return MaskResult(labels, list(cams), names, lost, info)
