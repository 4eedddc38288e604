"""Synchronising streams to the slowest one by timestamp, online.

The reference stream is the one with the lowest frame rate: every one of its frames becomes an
episode frame, and every other stream contributes the frame nearest in time. A stream with no
new frame since the previous episode frame (dropped), or whose nearest frame is further than
``tolerance_s`` away (late), is reported for that episode frame; its frame is then the nearest
one there is, and ``timestamps.json`` keeps that frame's own timestamp, so a reuse is visible
there too. Nothing is duplicated silently.

The episode starts at the first reference frame that every stream can match within the
tolerance (streams start at slightly different times) and ends when the reference stream
ends or another stream ends before it.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field

import numpy as np


@dataclass
class SyncReport:
    dropped: dict[str, list[int]] = field(default_factory=dict)  # stream -> episode frames with no new frame
    late: dict[str, list[tuple[int, float]]] = field(default_factory=dict)  # stream -> (frame, |dt| s)
    skipped_at_start: int = 0  # reference frames before every stream had started

    def lines(self) -> list[str]:
        out = [f"{s}: no new frame at episode frame(s) {_short(k)}: the previous frame was used "
               "(see timestamps.json)" for s, k in self.dropped.items() if k]
        out += [f"{s}: late at episode frame(s) {_short([k for k, _ in v])} (up to {max(d for _, d in v) * 1000:.0f} ms "
                "from the reference frame)" for s, v in self.late.items() if v]
        return out

    @property
    def clean(self) -> bool:
        return not any(self.dropped.values()) and not any(self.late.values())


def _short(ks: list[int]) -> str:
    return ", ".join(map(str, ks[:10])) + (f" and {len(ks) - 10} more" if len(ks) > 10 else "")


class Synchroniser:
    """Feed frames with ``push``/``end``; take synchronised episode frames with ``pop``."""

    def __init__(self, streams: list[str], reference: str, tolerance_s: float) -> None:
        if reference not in streams:
            raise ValueError(f"reference stream {reference!r} is not one of {streams}")
        self.streams, self.reference, self.tolerance_s = list(streams), reference, float(tolerance_s)
        self._buf: dict[str, deque] = {s: deque() for s in streams}
        self._ended: set[str] = set()
        self._last_t: dict[str, float] = {}
        self._used: dict[str, float] = {}  # stream -> timestamp of the frame used last
        self.n_frames = 0
        self.finished = False
        self.report = SyncReport(dropped={s: [] for s in streams if s != reference},
                                 late={s: [] for s in streams if s != reference})

    def push(self, stream: str, t: float, frame: np.ndarray) -> None:
        if stream in self._last_t and t <= self._last_t[stream]:
            return  # the same frame handed out again (a device's "newest frame"): not a new frame
        self._last_t[stream] = t
        self._buf[stream].append((t, frame))

    def end(self, stream: str) -> None:
        self._ended.add(stream)

    def _decidable(self, stream: str, t_ref: float) -> bool:
        """Whether the nearest frame of ``stream`` to ``t_ref`` is known (a later one arrived)."""
        buf = self._buf[stream]
        return stream in self._ended or (bool(buf) and buf[-1][0] >= t_ref)

    def pop(self) -> list[tuple[float, dict[str, tuple[float, np.ndarray]]]]:
        """Episode frames that can be decided now: [(t_ref, {stream: (t, frame)})]."""
        out = []
        ref = self._buf[self.reference]
        while ref and not self.finished:
            t_ref = ref[0][0]
            others = [s for s in self.streams if s != self.reference]
            if not all(self._decidable(s, t_ref) for s in others):
                break
            picks = {s: self._nearest(s, t_ref) for s in others}
            if any(p is None for p in picks.values()):  # a stream ended before the reference
                self.finished = True
                break
            if self.n_frames == 0 and any(abs(p[0] - t_ref) > self.tolerance_s for p in picks.values()):
                ref.popleft()  # not every stream has started yet
                self.report.skipped_at_start += 1
                continue
            k = self.n_frames
            for s, (t, _) in picks.items():
                if s in self._used and t == self._used[s]:
                    self.report.dropped[s].append(k)
                elif abs(t - t_ref) > self.tolerance_s:
                    self.report.late[s].append((k, abs(t - t_ref)))
                self._used[s] = t
            picks[self.reference] = ref.popleft()
            self.n_frames += 1
            out.append((t_ref, picks))
        if not ref and self.reference in self._ended:
            self.finished = True
        return out

    def _nearest(self, stream: str, t_ref: float) -> tuple[float, np.ndarray] | None:
        buf = self._buf[stream]
        if not buf:
            return None
        ts = np.array([t for t, _ in buf])
        j = int(np.argmin(np.abs(ts - t_ref)))
        if stream in self._ended and j == len(buf) - 1 and ts[j] < t_ref - self.tolerance_s:
            return None  # past this stream's end
        for _ in range(j):  # frames before the nearest can never be nearest again
            buf.popleft()
        return buf[0]
