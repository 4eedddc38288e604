"""Task worlds: the simulator side of a task (its scene, demonstrator script, prompts, default
duration and truth judge), one module per world, found by name.

``load_world(name)`` imports ``sim.tasks.<name>`` or, for a dotted name (``my_pkg.my_world``),
that module, so a world can live outside this package. ``tasks.<task>.world`` in params.yaml
names it (default: the task's own name, ``pipeline.tasks.TaskSpec.world_name``).

A world module defines (see sim/tasks/stack.py, and docs/own-task.md for a walk-through):

    PROMPTS: Prompts            what the detector is told: the manipulated object and the context
    DURATION_S: float           default episode length (simulate.duration_s.<task> overrides it)
    def scene(rng, cfg, variant) -> sim.scenes.Layout
                                the task objects, their MJCF, the target and the clutter keep-out;
                                every random draw from ``rng``
    demonstrator                the script: a class taking (scene, model, rng, cfg.demonstrator,
                                duration_s, pad_reader), e.g. sim.pick_carry_place.PickCarryPlace
    def judge(trial: sim.judge.Trial) -> dict
                                {outcome: success | process_failure | outcome_failure, reason, ...}

and optionally
    def outcome(scene, object_poses) -> dict
                                whether the final poses fulfil the task ({"success": bool, ...});
                                default sim.judge.resting_on (the object upright on its target);
                                with a ``state`` parameter it is also given (model, data): what
                                is not a scene object (sim/tasks/pour.py: the water)
    def episode_variant(n) -> str | None
                                the scene variant of episode n / trial seed n (default None)
    def trial_variant(n) -> str | None
                                the scene variant of trial seed n, when a trial starts from other
                                scenes than the demonstrations show (default episode_variant)
    PICKS: int                  picks in one trial (default 1); tasks.<task>.picks must say the
                                same (sim/tasks/texture_sort.py: two prisms, one pick each)
    MOVABLE_CONTEXT: tuple[str, ...]
                                context objects the task is meant to move (not collisions)
    def observe(log: sim.judge.TrialLog, scene, object_poses, t) -> None
                                called at every recorded step (sim/trial_recorder.py) to add the
                                world's own series to ``log.extra`` for its judge (sweep: the
                                broom head's height and progress); a ``state`` parameter gets
                                (model, data), as for ``outcome``
    ASSETS: str                 extra MJCF <asset> entries (textures, materials) the scene uses
    CRUSH_N: float              the manipulated object is fragile: the recorder watches the grip
                                every physics step (sim/trial_recorder.py) and the world's judge
                                fails a pad force past this (sim/tasks/fragile_cup.py)
"""

from __future__ import annotations

import importlib
import inspect
import pkgutil
from dataclasses import dataclass
from functools import lru_cache
from types import ModuleType
from typing import Any

from pipeline.formats import Prompts

REQUIRED = ("PROMPTS", "DURATION_S", "scene", "demonstrator", "judge")


@dataclass(frozen=True)
class World:
    """A loaded task world: the module's entries with their defaults filled in."""

    name: str
    module: ModuleType
    prompts: Prompts
    duration_s: float
    movable_context: tuple[str, ...]
    assets: str
    crush_n: float | None = None  # CRUSH_N: watch the grip every physics step
    picks: int = 1  # PICKS: picks in one trial

    def scene(self, rng, cfg, variant):
        return self.module.scene(rng, cfg, variant)

    def judge(self, trial) -> dict[str, Any]:
        return self.module.judge(trial)

    def outcome(self, scene, object_poses, state=None) -> dict[str, Any]:
        """``state``: (model, data) of the finished episode, for a world whose outcome asks for it."""
        fn = getattr(self.module, "outcome", None)
        if fn is None:
            from sim.judge import resting_on

            return resting_on(scene, object_poses)
        return fn(scene, object_poses, state=state) if _takes_state(fn) else fn(scene, object_poses)

    def observe(self, log, scene, object_poses, t: float, state=None) -> None:
        fn = getattr(self.module, "observe", None)
        if fn is None:
            return
        if _takes_state(fn):
            fn(log, scene, object_poses, t, state=state)
        else:
            fn(log, scene, object_poses, t)

    def episode_variant(self, n: int) -> str | None:
        fn = getattr(self.module, "episode_variant", None)
        return None if fn is None else fn(int(n))

    def trial_variant(self, n: int) -> str | None:
        fn = getattr(self.module, "trial_variant", None)
        return self.episode_variant(n) if fn is None else fn(int(n))

    def demonstrator(self, *args, **kwargs):
        return self.module.demonstrator(*args, **kwargs)


@lru_cache(maxsize=None)
def _takes_state(fn) -> bool:
    """Whether a world's ``outcome`` or ``observe`` asks for the simulator state."""
    return "state" in inspect.signature(fn).parameters


def known_worlds() -> list[str]:
    """The worlds in this package (a dotted module path names any other)."""
    return sorted(m.name for m in pkgutil.iter_modules(__path__) if not m.name.startswith("_"))


@lru_cache(maxsize=None)
def load_world(name: str) -> World:
    """The world module ``sim.tasks.<name>``, or the module at dotted path ``name``."""
    module_name = name if "." in name else f"{__name__}.{name}"
    try:
        module = importlib.import_module(module_name)
    except ModuleNotFoundError as e:
        if e.name != module_name and not module_name.startswith(f"{e.name}."):
            raise  # the world module exists but imports something missing
        raise ValueError(f"unknown task world {name!r}: no module {module_name} (worlds in sim/tasks: "
                         f"{', '.join(known_worlds())}; or give tasks.<task>.world as a dotted "
                         f"module path)") from None
    missing = [k for k in REQUIRED if not hasattr(module, k)]
    if missing:
        raise ValueError(f"task world {name!r} ({module.__file__}) lacks {', '.join(missing)} "
                         f"(a world defines {', '.join(REQUIRED)}; see sim/tasks/__init__.py)")
    prompts = module.PROMPTS
    if not isinstance(prompts, Prompts) or not prompts.manipulated:
        raise ValueError(f"task world {name!r}: PROMPTS must be a pipeline.formats.Prompts naming the "
                         f"manipulated object, got {prompts!r}")
    duration = float(module.DURATION_S)
    if not duration > 0:
        raise ValueError(f"task world {name!r}: DURATION_S must be positive, got {duration}")
    movable = tuple(getattr(module, "MOVABLE_CONTEXT", ()))
    unknown = [m for m in movable if m not in prompts.context]
    if unknown:
        raise ValueError(f"task world {name!r}: MOVABLE_CONTEXT names {unknown}, which are not context "
                         f"prompts ({list(prompts.context)})")
    crush = getattr(module, "CRUSH_N", None)
    if crush is not None and not (isinstance(crush, (int, float)) and not isinstance(crush, bool) and crush > 0):
        raise ValueError(f"task world {name!r}: CRUSH_N must be a positive force in N (a number), got {crush!r}")
    picks = getattr(module, "PICKS", 1)
    if isinstance(picks, bool) or not isinstance(picks, int) or picks < 1:
        raise ValueError(f"task world {name!r}: PICKS must be a whole number >= 1, got {picks!r}")
    return World(name, module, prompts, duration, movable, str(getattr(module, "ASSETS", "")),
                 None if crush is None else float(crush), picks)


def _spec(task: str, params_path=None):
    """``tasks.<task>`` of params.yaml, or None when there is no params.yaml or no such task."""
    from pipeline.config import load_section
    from pipeline.config import params_path as resolve
    from pipeline.tasks import TaskSpec  # noqa: F401  (registers the tasks section's type)

    if not resolve(params_path).is_file():
        return None
    return (load_section("tasks", params_path) or {}).get(task)


def world_name(task: str, params_path=None) -> str:
    """The world of ``task``: ``tasks.<task>.world`` when params.yaml defines the task, else the
    task's own name (a bare call, e.g. ``RobotWorld("stack", seed)`` in a test)."""
    spec = _spec(task, params_path)
    return task if spec is None else spec.world_name(task)


def check_spec(task: str, spec, world: World) -> None:
    """The spec's prompts (when given) must be the world's: the detector is told what the
    scene holds. Its picks must be the world's: a trial is what the world's judge judges."""
    if spec is not None and spec.picks != world.picks:
        raise ValueError(f"params.yaml: tasks.{task}.picks is {spec.picks}, but a trial of world {world.name!r} "
                         f"is {world.picks} pick(s): set tasks.{task}.picks: {world.picks}")
    if spec is None or spec.prompts is None:
        return
    given = spec.prompts.to_prompts()
    if (given.manipulated, tuple(given.context)) != (world.prompts.manipulated, tuple(world.prompts.context)):
        raise ValueError(
            f"params.yaml: tasks.{task}.prompts {{manipulated: {given.manipulated!r}, context: "
            f"{list(given.context)}}} disagree with world {world.name!r}'s "
            f"{{manipulated: {world.prompts.manipulated!r}, context: {list(world.prompts.context)}}}: "
            f"make them equal, or leave tasks.{task}.prompts out to use the world's")


def world_for(task: str, params_path=None, world: str | None = None) -> World:
    """The loaded world of ``task`` (``world`` names it explicitly; else params.yaml's
    ``tasks.<task>.world``, else the task's name), its spec's prompts checked against it."""
    spec = _spec(task, params_path)
    name = world or (task if spec is None else spec.world_name(task))
    loaded = load_world(name)
    check_spec(task, spec, loaded)
    return loaded
