"""A closed-loop trial's per-step trace, for the Rerun view (`ocra show trial`), and its result (TrialResult).

What the runner knows at each control step and a trial's video and trials.json do not keep:

    step (S,) int, t_s (S,) float                  control step index and clock time
    T_world_object (S, 4, 4)                        the perceived object pose
    chunk_T_world_tcp (S, K, 4, 4)                  the predicted chunk still to execute, as TCP
                                                    targets in the world frame (NaN-padded to K)
    grip_target_n (S,), grip_command_n (S,)         the policy's grip force and the PID's command
    measured_normal_n (S, pads)                     each pad's measured normal force
    events [(step, text)]                           safety events and releases, in order

Saved beside the trial's video as trial_XX.trace.npz (+ its events in the npz too). Recording
it is one call per control step (`record`) and one `save` after the trial; the viewer reads it
with `load` and logs it with `log_to_rerun`.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np


def trace_path(video_path: str | os.PathLike) -> Path:
    p = Path(video_path)
    return p.with_name(p.stem + ".trace.npz")


@dataclass
class TrialTrace:
    step: list[int] = field(default_factory=list)
    t_s: list[float] = field(default_factory=list)
    T_world_object: list[np.ndarray] = field(default_factory=list)
    chunk_T_world_tcp: list[np.ndarray] = field(default_factory=list)
    grip_target_n: list[float] = field(default_factory=list)
    grip_command_n: list[float] = field(default_factory=list)
    measured_normal_n: list[np.ndarray] = field(default_factory=list)
    events: list[tuple[int, str]] = field(default_factory=list)

    def record(self, step: int, t_s: float, T_world_object, chunk_T_world_tcp, grip_target_n: float,
               grip_command_n: float, measured_normal_n) -> None:
        self.step.append(int(step))
        self.t_s.append(float(t_s))
        self.T_world_object.append(np.asarray(T_world_object, dtype=np.float64).reshape(4, 4))
        self.chunk_T_world_tcp.append(np.asarray(chunk_T_world_tcp, dtype=np.float64).reshape(-1, 4, 4))
        self.grip_target_n.append(float(grip_target_n))
        self.grip_command_n.append(float(grip_command_n))
        self.measured_normal_n.append(np.atleast_1d(np.asarray(measured_normal_n, dtype=np.float64)))

    def event(self, step: int, text: str) -> None:
        self.events.append((int(step), str(text)))

    def save(self, path: str | os.PathLike) -> Path:
        """Write the trace as one npz, atomically."""
        from pipeline.store import atomic_path

        K = max((len(c) for c in self.chunk_T_world_tcp), default=0)
        chunks = np.full((len(self.step), K, 4, 4), np.nan)
        for i, c in enumerate(self.chunk_T_world_tcp):
            chunks[i, : len(c)] = c
        pads = max((len(m) for m in self.measured_normal_n), default=0)
        with atomic_path(path) as tmp:
            with open(tmp, "wb") as f:
                np.savez_compressed(
                    f, step=np.asarray(self.step, np.int64), t_s=np.asarray(self.t_s),
                    T_world_object=np.asarray(self.T_world_object).reshape(-1, 4, 4), chunk_T_world_tcp=chunks,
                    grip_target_n=np.asarray(self.grip_target_n), grip_command_n=np.asarray(self.grip_command_n),
                    measured_normal_n=np.asarray(self.measured_normal_n, float).reshape(len(self.step), pads),
                    events=np.asarray(json.dumps(self.events)))
        return Path(path)

    @classmethod
    def load(cls, path: str | os.PathLike) -> "TrialTrace":
        with np.load(path) as z:
            missing = {"step", "T_world_object", "chunk_T_world_tcp", "grip_target_n"} - set(z.files)
            if missing:
                raise ValueError(f"{path}: not a trial trace (missing {sorted(missing)})")
            return cls(z["step"].tolist(), z["t_s"].tolist(), list(z["T_world_object"]),
                       [c[~np.isnan(c[:, 0, 0])] for c in z["chunk_T_world_tcp"]], z["grip_target_n"].tolist(),
                       z["grip_command_n"].tolist(), list(z["measured_normal_n"]),
                       [tuple(e) for e in json.loads(str(z["events"]))])

    def log_to_rerun(self, rr, rec) -> list[str]:
        """Log the trace on the `step` timeline; returns the entity paths."""
        for i, s in enumerate(self.step):
            rec.set_time("step", sequence=s)
            T = self.T_world_object[i]
            rec.log("world/object", rr.Transform3D(translation=T[:3, 3], mat3x3=T[:3, :3]))
            chunk = self.chunk_T_world_tcp[i]
            if len(chunk):
                rec.log("world/predicted_chunk", rr.LineStrips3D([chunk[:, :3, 3]], colors=[0, 180, 255]))
                rec.log("world/predicted_chunk/targets", rr.Points3D(chunk[:, :3, 3], radii=0.003))
            rec.log("grip/target_n", rr.Scalars(self.grip_target_n[i]))
            rec.log("grip/command_n", rr.Scalars(self.grip_command_n[i]))
            for p, f in enumerate(self.measured_normal_n[i]):
                rec.log(f"grip/measured_normal_n/pad{p}", rr.Scalars(float(f)))
        for s, text in self.events:
            rec.set_time("step", sequence=s)
            rec.log("events", rr.TextLog(text, level="WARN"))
        rec.log("world/object_path", rr.LineStrips3D([np.asarray(self.T_world_object)[:, :3, 3]],
                                                     colors=[255, 200, 0]), static=True)
        return ["world/object", "world/object_path", "world/predicted_chunk", "grip/target_n", "grip/command_n",
                "grip/measured_normal_n"]


@dataclass
class TrialResult:
    """What deploy.runner.Runner.run returns: how the trial ended and its per-step timings."""

    completed: bool = False
    released: bool = False  # the gripper opened on the object (the release rule let go), on every pick
    picks_released: int = 0  # the picks let go so far (tasks.<task>.picks)
    stop_reason: str | None = None
    stop_detail: str = ""
    steps: int = 0
    step_ms: list[float] = field(default_factory=list)  # observe -> command; sensor reads and the release excluded
    step_cpu_ms: list[float] = field(default_factory=list)  # the same in this process's CPU time
    sense_ms: list[float] = field(default_factory=list)  # the adapters' reads (rendering in sim)
    perceive_ms: list[float] = field(default_factory=list)
    policy_ms: list[float] = field(default_factory=list)  # per prediction
    prediction_wait_ms: list[float] = field(default_factory=list)  # per step: waited for a chunk
    perceive_parts_ms: dict[str, list[float]] = field(default_factory=dict)  # stereo, masks, ... per step
    frames: list[np.ndarray] = field(default_factory=list)  # (H, C*W, 3) per step, for the video
    events: list[str] = field(default_factory=list)
    grip_feedback: str = "tactile"  # tactile | gripper_force
    trace: TrialTrace = field(default_factory=TrialTrace)  # per control step, for `ocra show trial`

    def add_step(self, step_ms: float, step_cpu_ms: float, sense_ms: float, perceive_ms: float,
                 perceive_parts_ms: dict[str, float]) -> None:
        """One control step's timings (the runner's loop), and the step counted."""
        self.step_ms.append(step_ms)
        self.step_cpu_ms.append(step_cpu_ms)
        self.sense_ms.append(sense_ms)
        self.perceive_ms.append(perceive_ms)
        for part, ms in perceive_parts_ms.items():
            self.perceive_parts_ms.setdefault(part, []).append(ms)
        self.steps += 1
