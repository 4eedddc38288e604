"""The `tasks` section of params.yaml: which tasks exist, where their raw episodes come from,
and each task's robot-side definition (its *spec*).

A task is either simulated (`source: sim`) or points at a folder of the user's own recordings
in the raw format (`source: /path/to/my_task`). Every stage then reads `raw_dir(task)`.

The spec is data, so that a recorded task on real hardware has it too: the text prompts, how
the dataset labels rotation, the robot's pre-grasp and grasp relative to the *perceived*
object, and the release rule. Deploy and the dataset read it from here; nothing else branches
on a task's name. A simulated task's world (scene, demonstrator, truth judge) is code: one
module in sim/tasks/ named by `world` (default: the task's own name).

    tasks:
      stack:
        source: sim
        episodes: 12
        seed: 0
        prompts: {manipulated: red cup, context: [brown box]}
        rotation: none                     # registered | yaw | none
        grasp: {approach: top, below_top_m: 0.035, pregrasp_m: 0.10}
        release: set_down                  # set_down | policy_force | hold
        params: {clouds.mask_erode_px: 0}  # this task's perception params, dotted keys (optional)
        cameras: [cam0]                    # the rig cameras its perception reads (optional; default all)

`params` sets simulation, perception and dataset params for one task only
(``TASK_PARAM_SECTIONS``), as `dvc exp run -S` names them: what a thin tool's clouds need, say,
a turning tool's label cleaning, or another rig preset for a twin of a task, without re-running
every other task's chain
(a key in the shared section re-hashes every task's episodes). The stages and the runner's online
perception read a section through ``task_section``.

`cameras` names the rig cameras the task's object clouds (and the runner's online perception)
are built from, in the rig's order; empty, every camera. The episodes still hold every camera:
masks and depth run on all of them, so one recording serves a two-view and a one-view task (the
paper's single-view depth analysis is Stack's demonstrations seen through cam0 alone). Stereo
depth needs two cameras; sensor depth works with one.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pipeline.config import ParamsError, load_section, register_section_type, section
from pipeline.formats import Prompts

DATA_ROOT = Path("data")

# registered: the registered SE(3) rotation; yaw: only its turn about the world's z (a tool held
#   upright: ocra_train.dataset.heading_track); none: the first frame's orientation throughout
ROTATION_MODES = ("registered", "yaw", "none")
GRASP_APPROACHES = ("top",)
# fit: the centre of the object's visible side (a circle fit: a cup); top: the centre of its
#   highest points (within ``top_band_m`` of its top: an upright handle, e.g. a broom's)
GRASP_CENTRES = ("fit", "top")
# set_down: release when the policy's grip force stays low after the carry, or drops while the
#   pads show a support (deploy.release holds the thresholds);
# policy_force: release only when the policy's force stays low (no tactile support check);
# hold: never release (a tool task: the trial completes when the motion ends).
RELEASE_RULES = ("set_down", "policy_force", "hold")
# the sections a task's `params` may set: the per-episode perception chain and the runner's
# online perception read them, the dataset its labels' cleaning (a tool that turns needs other
# cleaning than a cup carried upright), and the simulator its rig and looks (one world on two
# rig presets, each with its own metrics); training reads its section whole
TASK_PARAM_SECTIONS = ("simulate", "depth", "masks", "clouds", "trajectories", "dataset")


@dataclass(frozen=True)
class PromptSpec:
    """What the object detector and the online masks are told (the raw format's prompts)."""

    manipulated: str = ""
    context: tuple[str, ...] = ()

    def to_prompts(self) -> Prompts:
        return Prompts(self.manipulated, tuple(self.context))


@dataclass(frozen=True)
class GraspSpec:
    """The robot's pre-grasp and grasp, relative to the perceived object at the first frame.

    The object frame is the perceived one (the trajectories stage's: its cloud's centroid,
    world axes). ``offset_m`` moves the grasp point in that frame (e.g. onto a handle);
    ``yaw_deg`` turns the gripper about the approach axis.
    """

    approach: str = "top"  # top: descend along the world's -z onto the object
    below_top_m: float = 0.035  # the grasp point, this far below the object's perceived top
    pregrasp_m: float = 0.10  # the pre-grasp, this far back along the approach from the grasp
    min_height_m: float = 0.03  # never grasp lower than this above the table
    offset_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    yaw_deg: float = 0.0
    centre: str = "fit"  # where the grasp's xy comes from (GRASP_CENTRES)
    top_band_m: float = 0.03  # centre "top": the points this close to the perceived top
    # the grasp closes with the policy's force (its first chunk's largest), at least this: that
    # chunk is predicted before contact and may say ~0 (a fragile object's task sets it lower)
    close_min_n: float = 5.0

    def __post_init__(self) -> None:
        if not self.close_min_n >= 0:
            raise ValueError(f"grasp.close_min_n must be >= 0 N, got {self.close_min_n}")
        if self.approach not in GRASP_APPROACHES:
            raise ValueError(f"grasp.approach must be one of {', '.join(GRASP_APPROACHES)}, got {self.approach!r}")
        if self.centre not in GRASP_CENTRES:
            raise ValueError(f"grasp.centre must be one of {', '.join(GRASP_CENTRES)}, got {self.centre!r}")
        if self.top_band_m <= 0:
            raise ValueError(f"grasp.top_band_m must be > 0, got {self.top_band_m}")
        if self.pregrasp_m < 0 or self.below_top_m < 0:
            raise ValueError("grasp.pregrasp_m and grasp.below_top_m must be >= 0")


@dataclass(frozen=True)
class TaskSpec:
    source: str = "sim"  # "sim" or a path to a raw task folder (<task>/rig.json, episodes/)
    episodes: int = 10  # simulated episodes (ignored for recorded tasks)
    seed: int = 0  # first simulation seed; episode i uses seed + i
    world: str | None = None  # sim/tasks/<world>.py; default: the task's own name
    prompts: PromptSpec | None = None  # None: a simulated task's world says them
    rotation: str = "registered"  # how the dataset labels rotation (yaw: heading only; none: translation only)
    grasp: GraspSpec = field(default_factory=GraspSpec)
    release: str = "set_down"
    params: dict[str, Any] = field(default_factory=dict)  # perception params for this task: {"clouds.x": v}
    # rotation: yaw: the turn about z under which the object looks the same (a two-faced broom
    # head: 180); its registered heading is unwrapped modulo it
    heading_period_deg: float = 360.0
    cameras: tuple[str, ...] = ()  # the rig cameras perception reads (empty: all)
    # picks per trial: the runner grasps, carries and releases this many times, each time the
    # object the manipulated prompt names then (texture_sort: "front red prism", twice)
    picks: int = 1

    def __post_init__(self) -> None:
        for name in self.cameras:
            if not str(name).isidentifier():
                raise ValueError(f"cameras: {name!r} is not a camera name (a plain identifier, e.g. cam0)")
        if len(set(self.cameras)) != len(self.cameras):
            raise ValueError(f"cameras: {list(self.cameras)} names a camera twice")
        if not 0 < self.heading_period_deg <= 360:
            raise ValueError(f"heading_period_deg must be in (0, 360], got {self.heading_period_deg}")
        for key in self.params:
            if str(key).split(".")[0] not in TASK_PARAM_SECTIONS or "." not in str(key):
                raise ValueError(f"params: {key!r} is not a dotted key of a section a task may set "
                                 f"({', '.join(TASK_PARAM_SECTIONS)}), e.g. 'clouds.mask_erode_px'")
        if isinstance(self.picks, bool) or not isinstance(self.picks, int) or self.picks < 1:
            raise ValueError(f"picks must be a whole number >= 1, got {self.picks!r}")
        if self.episodes <= 0:
            raise ValueError(f"episodes must be positive, got {self.episodes}")
        if self.rotation not in ROTATION_MODES:
            raise ValueError(f"rotation must be one of {', '.join(ROTATION_MODES)}, got {self.rotation!r}")
        if self.release not in RELEASE_RULES:
            raise ValueError(f"release must be one of {', '.join(RELEASE_RULES)}, got {self.release!r}")

    @property
    def simulated(self) -> bool:
        return self.source == "sim"

    def world_name(self, task: str) -> str:
        return self.world or task

    def overrides(self, section: str) -> dict[str, Any]:
        """This task's dotted overrides of one params section (empty: the shared section)."""
        return section_overrides(self.params, section)


def perceived_cameras(rig_cameras, cameras) -> list[str]:
    """The rig cameras a task's perception reads, in the rig's order: those in ``cameras`` (a
    task's ``cameras``; empty: all). Raises ValueError naming a camera the rig lacks."""
    rig_cameras = list(rig_cameras)
    missing = [c for c in cameras if c not in rig_cameras]
    if missing:
        raise ValueError(f"cameras: {list(missing)} not in the rig (its cameras: {', '.join(rig_cameras)})")
    return [c for c in rig_cameras if not cameras or c in cameras]


def section_overrides(params: dict[str, Any] | None, section: str) -> dict[str, Any]:
    """The dotted keys of ``params`` (a task's ``params``) that override ``section``."""
    return {k: v for k, v in (params or {}).items() if k.split(".")[0] == section}


register_section_type("tasks", dict[str, TaskSpec])


def load_tasks(path=None) -> dict[str, TaskSpec]:
    tasks = load_section("tasks", path)
    if not tasks:
        raise ParamsError("params.yaml: section 'tasks' lists no task (add e.g. 'stack: {source: sim}')")
    return tasks


@section("demo")
@dataclass(frozen=True)
class DemoParams:
    """`make demo`, the quick tour: the tasks it runs (stages.demo_targets); `make paper` runs
    every task in `tasks`."""

    tasks: tuple[str, ...] = ("stack", "weight_sort")

    def __post_init__(self) -> None:
        if not self.tasks:
            raise ValueError("demo.tasks lists no task (e.g. [stack])")


def demo_tasks(path=None) -> list[str]:
    """params.yaml demo.tasks, each checked against `tasks`."""
    tasks, names = load_tasks(path), list(load_section("demo", path).tasks)
    unknown = [t for t in names if t not in tasks]
    if unknown:
        raise ParamsError(f"params.yaml: demo.tasks names {unknown}, which tasks does not define; "
                          f"defined: {', '.join(tasks)}")
    return names


def task_spec(task: str, path=None) -> TaskSpec:
    tasks = load_tasks(path)
    if task not in tasks:
        raise ParamsError(f"params.yaml: tasks.{task} is not defined; defined: {', '.join(tasks)}")
    return tasks[task]


def task_section(section: str, task: str, path=None):
    """A params section as one task's stages see it: the shared section with the task's
    `params` applied (validated as a whole)."""
    return load_section(section, path, overrides=task_spec(task, path).overrides(section) or None)


def raw_dir(task: str) -> Path:
    """Where stages read a task's raw episodes (the simulate stage fills it)."""
    return DATA_ROOT / "raw" / task


def stage_dir(stage: str, task: str) -> Path:
    return DATA_ROOT / stage / task


def metrics_path(stage: str, task: str) -> Path:
    return Path("metrics") / stage / f"{task}.json"


def dataset_path(task: str) -> Path:
    """The dataset stage's output for a task (windows of observations and actions)."""
    return DATA_ROOT / "dataset" / f"{task}.zarr"


def train_dir(task: str) -> Path:
    """The train stage's output: one folder per variant, resumable checkpoints inside."""
    return Path("models") / task / "train"


def frozen_dir(task: str) -> Path:
    """The export stage's output, what evaluate and deploy load: one folder per variant."""
    return Path("models") / task / "frozen"
