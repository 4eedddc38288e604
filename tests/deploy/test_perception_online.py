"""The online mask tracker is the batch classical tracker fed one frame at a time."""

import numpy as np

from deploy.perception_online import _OnlineTrack
from pipeline.masks.classical import track
from pipeline.masks.config import ClassicalParams


def _candidates(seed: int = 0) -> np.ndarray:
    """A box moving right, hidden for three frames, a same-coloured speck appearing later, noise."""
    rng = np.random.default_rng(seed)
    c = np.zeros((30, 64, 64), bool)
    for t in range(30):
        c[t, 20:40, 10 + t:22 + t] = t not in (8, 9, 10)
        if t > 15:
            c[t, 5:9, 50:60] = True
        c[t] ^= rng.random((64, 64)) < 0.02
    return c


def test_online_track_matches_the_batch_track_frame_by_frame():
    p = ClassicalParams()
    cands = _candidates()
    masks, lost = track(cands, p)
    assert lost == [8, 9, 10] and masks[20].any()
    online = _OnlineTrack(p)
    got = np.stack([online.step(c) for c in cands])
    np.testing.assert_array_equal(got, masks)


def test_online_track_acquires_once_the_object_shows():
    p = ClassicalParams()
    cands = _candidates()
    cands[:3] = False  # nothing there yet: the online tracker keeps trying to acquire
    online = _OnlineTrack(p)
    got = [online.step(c) for c in cands]
    assert not any(g.any() for g in got[:3])
    expected, _ = track(cands[3:], p)
    np.testing.assert_array_equal(np.stack(got[3:]), expected)
