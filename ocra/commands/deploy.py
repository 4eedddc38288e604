"""`ocra deploy`: a frozen policy in closed loop, on the simulated robot or through the hardware adapters.

    ocra deploy trial stack --variant ours --video trial.mp4   # one simulated trial, like the evaluate stage
    ocra deploy check                                          # can the adapters in deploy.hardware start?
    ocra deploy run models/stack/frozen/ours --rig rig.json --manipulated "blue cup" --context "red cup"
"""

from __future__ import annotations

from pathlib import Path

import typer
from rich.console import Console
from rich.table import Table

app = typer.Typer(help="Run a frozen policy in closed loop: simulated trials, or a robot through the adapters.",
                  no_args_is_help=True)


def _fail(message: str) -> None:
    Console(stderr=True).print(f"[red]error:[/red] {message}")
    raise typer.Exit(2)


@app.command("trial")
def trial(
    task: str = typer.Argument(..., help="task name from params.yaml"),
    variant: str = typer.Option("ours", help="which export of models/<task>/frozen/ to run"),
    seed: int = typer.Option(None, help="initial-state seed (default: the first evaluation trial's)"),
    video: Path = typer.Option(None, help="write both cameras side by side to this mp4"),
    max_s: float = typer.Option(None, help="trial length in simulated seconds (default evaluate.max_trial_s)"),
) -> None:
    """One simulated closed-loop trial of a frozen policy, scored like the evaluate stage."""
    import dataclasses

    from deploy.perception_online import force_model_or_none
    from deploy.policy_files import load_frozen, takes_touch
    from pipeline.config import ParamsError, load_section
    from pipeline.tasks import frozen_dir
    from stages.evaluate import run_trial, trial_seeds

    try:
        params = load_section("evaluate")
        if max_s is not None:
            params = dataclasses.replace(params, max_trial_s=max_s)
        seed = trial_seeds(task, params)[0] if seed is None else seed
        policy = load_frozen(frozen_dir(task) / variant)
    except (ParamsError, FileNotFoundError, ValueError) as e:
        _fail(str(e))
    force_model = force_model_or_none() if takes_touch(policy) else None  # no touch: none needed
    t = run_trial(task, policy, seed, params, force_model=force_model, video_path=video)
    table = Table(title=f"{task}/{variant}, seed {seed}")
    table.add_column("figure")
    table.add_column("value", justify="right")
    for k in ("outcome", "reason", "steps", "sim_s", "wall_s", "control_step_ms_p50", "control_step_ms_p95",
              "perceive_ms_p50", "policy_ms_p50", "grip_feedback"):
        v = t.get(k)
        table.add_row(k, f"{v:.3g}" if isinstance(v, float) else str(v))
    if video is not None:
        table.add_row("video", str(video))
    Console().print(table)


def _adapter_contexts(kind: str, hardware) -> list[dict]:
    """One build per camera for cameras (named by the RealSense serial map), per pad for pad
    cameras (named by deploy.hardware.tactile_camera.sources), else one."""
    if kind == "camera" and hardware.camera == "realsense":
        return [{"camera": c} for c in sorted(hardware.realsense.serials)] or [{"camera": "cam0"}]
    if kind == "tactile" and hardware.tactile == "camera":
        return [{"pad": p} for p in sorted(hardware.tactile_camera.sources)] or [{"pad": "left"}, {"pad": "right"}]
    return [{}]


@app.command("check")
def check() -> None:
    """Start every adapter deploy.hardware names, report it and close it again; nothing moves."""
    from deploy.interfaces import ADAPTER_KINDS, HardwareError, make_adapter
    from pipeline.config import ParamsError, load_section

    try:
        params = load_section("deploy")
    except ParamsError as e:
        _fail(str(e))
    table = Table(title="deploy.hardware")
    for col in ("kind", "adapter", "status"):
        table.add_column(col)
    failed = False
    for kind in ADAPTER_KINDS:
        name = getattr(params.hardware, kind)
        if name == "sim":
            table.add_row(kind, name, "simulated: `ocra deploy trial` / the evaluate stage build it")
            continue
        for ctx in _adapter_contexts(kind, params.hardware):
            label = f"{name} {ctx.get('camera', ctx.get('pad', ''))}".strip()
            try:
                make_adapter(kind, name, params, **ctx).close()
                table.add_row(kind, label, "[green]ok[/green]")
            except (HardwareError, ImportError, OSError) as e:
                failed = True
                table.add_row(kind, label, f"[red]{e}[/red]")
    Console().print(table)
    if failed:
        raise typer.Exit(2)


@app.command("run")
def run(
    policy_dir: Path = typer.Argument(..., help="a frozen export folder (encoder.pt2 + denoiser.pt2 + programs.json, ...)"),
    rig: Path = typer.Option(..., help="the real rig's rig.json (cameras, pads, T_world_robot_base)"),
    task: str = typer.Option(None, help="the task in params.yaml whose grasp, release rule and prompts to use"),
    manipulated: str = typer.Option(None, help="text prompt of the object to move (default: the task's)"),
    context: list[str] = typer.Option(None, help="text prompts of the context objects (default: the task's)"),
    max_s: float = typer.Option(30.0, help="stop after this many seconds"),
    video: Path = typer.Option(None, help="write what the cameras saw to this mp4"),
) -> None:
    """Drive the robot named in deploy.hardware with a frozen policy (wall clock, receding horizon).

    Every adapter must be real hardware (`ocra deploy check` first); the safety monitor's limits
    (deploy.safety, deploy.force) apply as in simulation.
    """
    from deploy.interfaces import ADAPTER_KINDS, HardwareError, make_adapter
    from deploy.policy_files import load_frozen
    from deploy.runner import Runner
    from pipeline.config import ParamsError, load_section
    from pipeline.formats import FormatError, Prompts, read_rig
    from pipeline.tasks import TaskSpec, task_spec

    try:
        params = load_section("deploy")
        spec = task_spec(task) if task else TaskSpec()
        if manipulated is None and spec.prompts is None:
            raise ValueError("name the object to move: --manipulated, or --task with tasks.<name>.prompts")
        prompts = Prompts(manipulated, tuple(context or ())) if manipulated else spec.prompts.to_prompts()
        rig_info = read_rig(rig.parent if rig.name == "rig.json" else rig)
        policy = load_frozen(policy_dir)
    except (ParamsError, FormatError, FileNotFoundError, ValueError) as e:
        _fail(str(e))
    simulated = [k for k in ADAPTER_KINDS if getattr(params.hardware, k) == "sim"]
    if simulated:
        _fail(f"deploy.hardware.{simulated[0]} is 'sim': `ocra deploy run` drives real hardware; "
              "use `ocra deploy trial` for the simulated robot")
    hw = params.hardware
    opened: list = []
    try:
        robot = make_adapter("robot", hw.robot, params)
        opened.append(robot)
        gripper = make_adapter("gripper", hw.gripper, params)
        opened.append(gripper)
        cams = {c: make_adapter("camera", hw.camera, params, camera=c) for c in rig_info.camera_names}
        opened += list(cams.values())
        pads = {p: make_adapter("tactile", hw.tactile, params, pad=p) for p in rig_info.tactile_pads}
        opened += list(pads.values())
        runner = Runner(policy, rig_info, prompts, robot, gripper, cams, pads, params,
                        record_video=video is not None, spec=spec)
        res = runner.run(max_s)
    except HardwareError as e:
        _fail(str(e))
    finally:
        for adapter in opened:
            adapter.close()
    if video is not None and res.frames:
        import numpy as np

        from pipeline.video import write_video

        write_video(video, np.stack(res.frames), fps=params.rate_hz, crf=23, pix_fmt="yuv420p")
    Console().print(f"completed: {res.completed}; stop: {res.stop_reason or '-'} {res.stop_detail or ''}; "
                    f"{res.steps} steps")
