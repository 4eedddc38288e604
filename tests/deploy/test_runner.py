"""The deploy runner: it cannot reach truth, starts from perception, stops safely, completes a trial."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
DEPLOY_FILES = sorted((ROOT / "deploy").glob("*.py"))
PROTOCOL_METHODS = {"robot": {"get_state", "move_to", "stop", "close"},
                    "gripper": {"set_force", "set_position", "get_state", "close"},
                    "camera": {"read", "close"}, "tactile": {"read", "close"},
                    "depth_camera": {"read", "read_depth", "close"}}


def _imports(path: Path) -> set[str]:
    mods = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            mods |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module:
            mods.add(node.module)
    return mods


@pytest.mark.parametrize("path", [p for p in DEPLOY_FILES if p.name in ("runner.py", "perception_online.py")],
                         ids=lambda p: p.name)
def test_runner_code_never_imports_sim_or_names_truth(path):
    mods = _imports(path)
    assert not [m for m in mods if m == "sim" or m.startswith("sim.")], mods
    assert not [m for m in mods if m == "ocra_train" or m.startswith("ocra_train.")]
    tree = ast.parse(path.read_text())
    names = {n.id for n in ast.walk(tree) if isinstance(n, ast.Name)} | \
        {n.attr for n in ast.walk(tree) if isinstance(n, ast.Attribute)}
    strings = [n.value for n in ast.walk(tree) if isinstance(n, ast.Constant) and isinstance(n.value, str)]
    assert not [n for n in names if "truth" in n.lower() or n in ("object_poses", "scene", "model", "data")]
    # docstrings may explain the fence; no string may name a truth path or array
    code_strings = [s for s in strings if "\n" not in s]
    assert not [s for s in code_strings if "truth" in s.lower() or "object_poses" in s]


def test_importing_the_runner_loads_no_simulator():
    code = ("import sys, deploy.runner, deploy.perception_online, ocra.bench.deploy; "
            "bad = [m for m in sys.modules if m == 'sim' or m.startswith('sim.') or m == 'mujoco']; "
            "print(bad); sys.exit(1 if bad else 0)")
    r = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr


class Guard:
    """Exposes only the Protocol's methods of an adapter and records what the runner calls."""

    def __init__(self, inner, kind: str, calls: set) -> None:
        object.__setattr__(self, "_inner", inner)
        object.__setattr__(self, "_kind", kind)
        object.__setattr__(self, "_calls", calls)

    def __getattr__(self, name):
        kind = object.__getattribute__(self, "_kind")
        if name not in PROTOCOL_METHODS[kind]:
            raise AttributeError(f"the runner reached for {kind}.{name}, outside the {kind} Protocol")
        object.__getattribute__(self, "_calls").add(f"{kind}.{name}")
        return getattr(object.__getattribute__(self, "_inner"), name)


class ScriptedPolicy:
    """Stands in for a frozen export: lift 1 cm per step for 6 steps, lower, then release."""

    def __init__(self) -> None:
        from ocra_policy.config import PolicyConfig

        self.config = PolicyConfig(tactile="none", n_obs_steps=2, horizon=8, n_action_steps=4)
        self.calls = 0
        self.windows = []

    def predict(self, window, seed=0):
        self.windows.append({k: np.asarray(v).shape for k, v in window.items()})
        k = self.calls
        self.calls += 1
        a = np.zeros((4, 10), np.float32)
        a[:, 3:9] = [1, 0, 0, 0, 1, 0]
        a[:, 9] = 6.0
        if 1 <= k <= 3:
            a[:, 2] = 0.01 if k < 3 else -0.0125
        elif k > 3:
            a[:, 9] = 0.0  # the policy lets go
        return a

    def actions_to_poses(self, T_now, actions):
        from pipeline.actions import actions_to_poses

        return actions_to_poses(T_now, actions, "relative")


class TactileScripted(ScriptedPolicy):
    """The same script, configured as a policy that takes tactile input (so it gets touch)."""

    def __init__(self) -> None:
        super().__init__()
        from ocra_policy.config import PolicyConfig

        self.config = PolicyConfig(tactile="scratch", n_obs_steps=2, horizon=8, n_action_steps=4)


def _force_model():
    from pipeline.tactile.force_model import AnalyticForceModel

    return AnalyticForceModel(0.002, 0.0, 0.0, 0.8)


@pytest.fixture()
def world():
    from sim.config import SimConfig
    from sim.robot_env import RobotWorld

    w = RobotWorld("stack", 100_002, SimConfig(distractors=(2, 2)))
    yield w
    w.close()


def _runner(world, policy, calls, params=None, data_fps=10.0, force_model=None, spec=None):
    from deploy.config import DeployParams
    from deploy.interfaces import make_adapter
    from deploy.runner import Runner
    from stages.evaluate import SimClock

    p = params or DeployParams()
    rig = world.rig()
    robot = Guard(make_adapter("robot", "sim", p, world=world), "robot", calls)
    grip = Guard(make_adapter("gripper", "sim", p, world=world), "gripper", calls)
    cams = {c: Guard(make_adapter("camera", "sim", p, world=world, camera=c), "camera", calls) for c in rig.camera_names}
    pads = {k: Guard(make_adapter("tactile", "sim", p, world=world, pad=k), "tactile", calls) for k in rig.tactile_pads}
    return Runner(policy, rig, world.scene.prompts, robot, grip, cams, pads, p, SimClock(world), seed=0,
                  data_fps=data_fps, force_model=force_model, spec=spec)


def test_online_sensor_depth_reads_depth_cameras_and_refuses_plain_ones(world):
    from dataclasses import replace

    from deploy.config import DeployParams
    from deploy.interfaces import HardwareError, make_adapter
    from deploy.runner import Runner
    from pipeline.depth.config import DepthParams
    from stages.evaluate import SimClock

    p, rig = DeployParams(), world.rig()
    sensor = replace(DepthParams(), backend="sensor")
    robot, grip = make_adapter("robot", "sim", p, world=world), make_adapter("gripper", "sim", p, world=world)
    for kind in ("camera", "depth_camera"):
        calls: set = set()
        cams = {c: Guard(make_adapter("camera", "sim", p, world=world, camera=c), kind, calls) for c in rig.camera_names}
        def runner(cams=cams):
            return Runner(ScriptedPolicy(), rig, world.scene.prompts, robot, grip, cams, {}, p, SimClock(world),
                          depth_params=sensor)

        if kind == "camera":  # refused when the loop is built, before any step
            with pytest.raises(HardwareError, match="camera cam0: depth.backend=sensor needs a depth camera"):
                runner()
            assert calls == set()
        else:
            obs = runner().observe()
            assert obs["frame"].visible and set(obs["depth"]) == set(rig.camera_names)
            assert calls == {"depth_camera.read", "depth_camera.read_depth"}
    # depth params for a perception handed in would be ignored: refused, naming where they go
    from deploy.perception_online import OnlinePerception

    online = OnlinePerception(rig, world.scene.prompts, depth_params=sensor)
    with pytest.raises(ValueError, match="pass depth_params to the OnlinePerception you hand in"):
        Runner(ScriptedPolicy(), rig, world.scene.prompts, robot, grip, cams, {}, p, SimClock(world),
               perception=online, depth_params=sensor)


def test_playback_speed_sets_the_actions_per_control_step(world):
    from deploy.config import DeployParams, HorizonParams

    # (playback speed, demo fps, actions per 10 Hz control step)
    for speed, fps, stride in ((1.0, 20.0, 2), (0.5, 20.0, 1), (1.0, 40.0, 4), (0.5, 40.0, 2), (0.25, 20.0, 1)):
        p = DeployParams(horizon=HorizonParams(playback_speed=speed))
        assert _runner(world, ScriptedPolicy(), set(), p, data_fps=fps).planner.stride == stride, (speed, fps)
    with pytest.raises(ValueError, match="playback_speed"):
        HorizonParams(playback_speed=0.0)


def test_trial_from_perception_to_release_through_protocols_only(world):
    from sim.robot_env import truth_success

    calls: set = set()
    policy = ScriptedPolicy()
    runner = _runner(world, policy, calls)
    res = runner.run(max_s=6.0)
    assert res.stop_reason is None, res.stop_detail
    assert res.completed and res.released and any("released" in e for e in res.events)
    assert calls <= set().union(*({f"{k}.{m}" for m in ms} for k, ms in PROTOCOL_METHODS.items()))
    # the pre-grasp came from the cloud: within 1 cm of the true cup axis
    pre = np.array([float(x) for x in res.events[0].split("[")[1].split("]")[0].split(",")])
    cup0 = world.log.cup_start[:3, 3]
    assert np.linalg.norm(pre[:2] - cup0[:2]) < 0.01
    assert policy.windows[0]["observation.point_cloud"][0] == 2  # n_obs_steps window
    assert res.grip_feedback == "gripper_force"  # no tactile force model passed
    v = truth_success(world, res.stop_reason, res.completed)
    assert world.log.max_lift_m > 0.015
    assert v["outcome"] == "outcome_failure" and "off the brown box" in v["reason"], v
    assert len(res.frames) > res.steps and res.frames[0].shape == (224, 448, 3)
    # the trace: one row per control step, the chunk's first target is the step's command
    tr = res.trace
    assert tr.step == list(range(res.steps)) and len(tr.chunk_T_world_tcp) == res.steps
    assert all(c.shape[1:] == (4, 4) and len(c) >= 1 for c in tr.chunk_T_world_tcp)
    assert np.isfinite(tr.grip_command_n[0]) and np.isnan(tr.grip_command_n[-1])  # the last step released
    assert any("released" in text for _, text in tr.events) and tr.events[0][1].startswith("pre-grasp")


def test_gross_rotation_from_the_policy_is_a_safety_stop(world):
    from sim.robot_env import truth_success

    class Spinner(ScriptedPolicy):
        def predict(self, window, seed=0):
            a = super().predict(window, seed)
            c, s = np.cos(1.2), np.sin(1.2)
            a[:, 3:9] = [c, s, 0, -s, c, 0]  # 69 deg per step about z
            return a

    res = _runner(world, Spinner(), set()).run(max_s=4.0)
    assert res.stop_reason == "step_rotation"
    assert truth_success(world, res.stop_reason, res.completed)["outcome"] == "process_failure"


class Blip(ScriptedPolicy):
    """Lifts, then predicts one near-zero grip force mid-air (a low sample of a stochastic
    policy) before carrying on; the scripted release comes later."""

    def predict(self, window, seed=0):
        a = super().predict(window, seed)
        if self.calls == 3:  # the fourth chunk: lifted by then
            a[:, 9] = 6.0
            a[0, 9] = 0.0
        return a


def _release_step(res) -> int:
    return int([e for e in res.events if "released" in e][0].split("step ")[1].split()[0])


def test_one_low_grip_sample_mid_air_does_not_release(world):
    from deploy.config import DeployParams, ReleaseParams
    from sim.config import SimConfig
    from sim.robot_env import RobotWorld

    scripted = _release_step(_runner(world, ScriptedPolicy(), set()).run(max_s=6.0))
    twin = RobotWorld("stack", 100_002, SimConfig(distractors=(2, 2)))
    try:
        blip = _runner(twin, Blip(), set()).run(max_s=6.0)
    finally:
        twin.close()
    assert blip.completed and _release_step(blip) == scripted  # the blip was held through
    third = RobotWorld("stack", 100_002, SimConfig(distractors=(2, 2)))
    try:
        eager = _runner(third, Blip(), set(), DeployParams(release=ReleaseParams(confirm_steps=1))).run(max_s=6.0)
    finally:
        third.close()
    assert _release_step(eager) < scripted  # with no confirmation the blip itself lets go


def test_a_support_under_the_object_releases_at_the_first_low_step(world):
    """Pads pressed by a support (shear far from the carried weight's) while the policy lets go:
    release at once instead of waiting for confirm_steps, and no slip reflex on that shear;
    the task's release rule `policy_force` ignores the support and waits."""
    from deploy.config import ReleaseParams
    from pipeline.tasks import TaskSpec
    from sim.config import SimConfig
    from sim.robot_env import RobotWorld

    def trial(w, pressed: bool, rule: str = "set_down"):
        r = _runner(w, TactileScripted(), set(), force_model=_force_model(), spec=TaskSpec(release=rule))
        measured = r.pad_forces

        def pad_forces(obs):
            normal, shear = measured(obs)
            if pressed and r.policy.calls > 4:  # the release chunks: the cup is pushed onto a support
                shear = shear + 5.0
            return normal, shear

        r.pad_forces = pad_forces
        return r.run(max_s=6.0)

    plain = trial(world, False)
    results = {}
    for rule in ("set_down", "policy_force"):
        twin = RobotWorld("stack", 100_002, SimConfig(distractors=(2, 2)))
        try:
            results[rule] = trial(twin, True, rule)
        finally:
            twin.close()
    pressed = results["set_down"]
    assert plain.completed and pressed.completed
    assert "set down" in " ".join(pressed.events) and "set down" not in " ".join(plain.events)
    assert _release_step(pressed) < _release_step(plain)
    assert _release_step(results["policy_force"]) == _release_step(plain)
    # the rule itself: weight-sized shear is carried, a pushed or unloaded one is supported
    rule = ReleaseParams()
    assert not rule.supported(1.0, None) and not rule.supported(1.1, 1.0) and not rule.supported(0.9, 1.0)
    assert rule.supported(2.5, 1.0) and rule.supported(0.2, 1.0)
    assert not rule.supported(0.1, 0.3)  # under support_min_n from the carried value: noise
    with pytest.raises(ValueError, match="pushed_factor"):
        ReleaseParams(pushed_factor=1.0)


def test_release_rule_hold_keeps_the_object_and_completes(world):
    from pipeline.tasks import TaskSpec

    res = _runner(world, ScriptedPolicy(), set(), spec=TaskSpec(release="hold")).run(max_s=6.0)
    assert res.completed and res.stop_reason is None, res.stop_detail
    assert not res.released and not any("released" in e for e in res.events)
    assert any("completed at step" in e for e in res.events)
    _, pad_obj = world.pads.world_forces(world.data)
    assert np.any(pad_obj == 0)  # the cup is still between the pads


def test_the_task_grasp_spec_places_and_turns_the_grasp(world):
    """offset_m moves the grasp point in the perceived object frame; yaw_deg turns the gripper."""
    from pipeline.tasks import GraspSpec, TaskSpec

    spec = TaskSpec(grasp=GraspSpec(offset_m=(0.0, 0.004, 0.01), yaw_deg=30.0, below_top_m=0.03))
    runner = _runner(world, ScriptedPolicy(), set(), spec=spec)
    runner.approach_and_grasp()
    runner.planner.close()
    pre = np.array([float(x) for x in runner.result.events[0].split("[")[1].split("]")[0].split(",")])
    cup0 = world.log.cup_start[:3, 3]
    assert np.linalg.norm(pre[:2] - cup0[:2] - [0.0, 0.004]) < 0.01
    tcp = runner.robot.get_state().T_base_tcp
    yaw = np.degrees(np.arctan2(tcp[1, 0], tcp[0, 0]))
    assert abs(yaw - 30.0) < 2.0, yaw


@pytest.mark.parametrize("floor, closed", [(0.0, 6.0), (8.0, 8.0)])
def test_the_grasp_closes_with_the_policys_force_above_the_tasks_floor(world, floor, closed):
    """The grasp closes with the policy's predicted force (6 N here) where the task's
    close_min_n is lower (a fragile cup's 0), and with the floor where it is higher."""
    from pipeline.tasks import GraspSpec, TaskSpec

    runner = _runner(world, ScriptedPolicy(), set(), spec=TaskSpec(grasp=GraspSpec(close_min_n=floor)))
    runner.approach_and_grasp()
    runner.planner.close()
    assert f"grasp closed at {closed:.1f} N" in runner.result.events, runner.result.events
    with pytest.raises(ValueError, match="close_min_n"):
        GraspSpec(close_min_n=-1.0)


def test_the_first_chunk_is_predicted_during_the_settle_and_the_first_step_comes_as_before():
    """deploy.horizon.first_chunk_lead_steps: 1 starts the first chunk's prediction from the
    settle's observation one control step before the grasp phase ends (0: none in flight); the
    grasp phase lasts as long either way, so the first control step comes at the same time."""
    from dataclasses import replace

    from deploy.config import DeployParams
    from sim.config import SimConfig
    from sim.robot_env import RobotWorld

    ends = []
    for lead in (0, 1):  # the same world and seed, without and with the prefetch
        p = DeployParams()
        p = replace(p, horizon=replace(p.horizon, first_chunk_lead_steps=lead))
        w = RobotWorld("stack", 100_002, SimConfig(distractors=(2, 2)))
        try:
            policy = ScriptedPolicy()
            runner = _runner(w, policy, set(), params=p)
            runner.approach_and_grasp()
            in_flight = runner.planner._pending is not None
            first = runner.planner.next_target()
            runner.planner.close()
            ends.append(w.now)
        finally:
            w.close()
        assert in_flight == (lead > 0) and first is not None
        assert policy.calls == 2  # the grasp's force, then the first chunk (prefetched or not)
    assert ends[0] == pytest.approx(ends[1], abs=1e-9)


class PressingPolicy(ScriptedPolicy):
    """Presses the held cup 1 cm a step into the table for two chunks, then lets go."""

    def predict(self, window, seed=0):
        k, self.calls = self.calls, self.calls + 1
        a = np.zeros((4, 10), np.float32)
        a[:, 3:9] = [1, 0, 0, 0, 1, 0]
        a[:, 9] = 6.0 if k < 3 else 0.0
        if 1 <= k <= 2:
            a[:, 2] = -0.01
        return a


@pytest.mark.parametrize("margin", [0.0, None])
def test_the_held_floor_keeps_a_pressed_object_where_it_stood(world, margin):
    """With the floor (the default) no target puts the held cup's origin below where it stood
    at the grasp; without it (null) the policy's targets go into the table."""
    from dataclasses import replace

    from deploy.config import DeployParams

    p = DeployParams()
    p = replace(p, safety=replace(p.safety, held_floor_margin_m=margin))
    runner = _runner(world, PressingPolicy(), set(), params=p)
    targets = []
    move_to = runner.robot.move_to
    runner.robot.move_to = lambda T: (targets.append(np.array(T)), move_to(T))[1]
    runner.run(max_s=4.0)
    pivot = np.linalg.inv(runner.o2g.T_object_gripper)[:3, 3]
    stood = runner.to_base(runner._T_world_object0)[2, 3]
    held = targets[-len(runner.result.step_ms):]  # the control steps' targets, after the grasp
    lowest = min(float((T[:3, :3] @ pivot + T[:3, 3])[2]) for T in held)
    raised = [e for e in runner.safety.events if "raised" in e.detail]
    if margin is None:
        assert lowest < stood - 0.01 and not raised
    else:
        assert lowest >= stood - 1e-6 and raised


def test_plan_grasp_follows_the_spec_on_a_perceived_cylinder():
    from deploy.grasp import interpolate_pose, plan_grasp
    from pipeline.tasks import GraspSpec

    rng = np.random.default_rng(0)
    a = rng.uniform(-2.2, -0.9, 400)  # the side a camera sees
    z = rng.uniform(0.0, 0.1, 400)
    pts = np.c_[0.1 + 0.03 * np.cos(a), -0.05 + 0.03 * np.sin(a), z]
    plan = plan_grasp(pts, GraspSpec())
    assert np.allclose(plan.T_world_grasp[:2, 3], [0.1, -0.05], atol=2e-3)  # the axis, not the centroid
    assert plan.T_world_grasp[2, 3] == pytest.approx(np.percentile(z, 98) - 0.035)
    assert np.allclose(plan.T_world_pregrasp[:3, 3] - plan.T_world_grasp[:3, 3], [0, 0, 0.10])
    assert np.allclose(plan.T_world_grasp[:3, :3], np.eye(3))
    assert np.allclose(plan.T_world_object[:3, 3], pts.mean(0))
    low = plan_grasp(pts, GraspSpec(below_top_m=0.2, offset_m=(0.01, 0.0, 0.0), yaw_deg=90.0, pregrasp_m=0.05))
    assert low.T_world_grasp[2, 3] == pytest.approx(0.03)  # min_height_m
    assert low.T_world_grasp[0, 3] == pytest.approx(plan.T_world_grasp[0, 3] + 0.01)
    assert np.allclose(low.T_world_grasp[:3, :3], [[0, -1, 0], [1, 0, 0], [0, 0, 1]], atol=1e-12)
    half = interpolate_pose(plan.T_world_grasp, low.T_world_grasp, 0.5)
    assert np.degrees(np.arctan2(half[1, 0], half[0, 0])) == pytest.approx(45.0)


def test_tactile_policy_without_a_force_model_fails_at_start(world):
    with pytest.raises(ValueError, match="force model"):
        _runner(world, TactileScripted(), set())


def test_tactile_force_fields_feed_the_grip_loop(world):
    calls: set = set()
    runner = _runner(world, TactileScripted(), calls, force_model=_force_model())
    seen = []
    step = runner.control_step
    runner.control_step = lambda obs: (seen.append(runner.pad_forces(obs)[0]), step(obs))[1]
    res = runner.run(max_s=3.0)
    assert res.grip_feedback == "tactile" and "tactile.read" in calls
    assert seen and np.min(np.stack(seen)[:2]) > 0  # the loaded pads' fields carry normal force
    assert runner.policy.windows[-1]["observation.tactile"][:2] == (2, 2)  # both pads in the window


def test_a_policy_without_tactile_input_gets_no_touch_at_all(world):
    """The w/o-tactile ablations: pads and a force model handed in, yet the pads are never read,
    and the grip loop runs on the gripper's own force reading with no shear (no slip reflex,
    no support check)."""
    calls: set = set()
    runner = _runner(world, ScriptedPolicy(), calls, force_model=_force_model())
    fed, gripper_force = [], []
    grip_step, control_step = runner.grip.step, runner.control_step
    runner.grip.step = lambda r, normal, shear=0.0, dt=None: (fed.append((normal, shear)), grip_step(r, normal, shear))[1]
    runner.control_step = lambda obs: (gripper_force.append(obs["gripper"].force_n), control_step(obs))[1]
    res = runner.run(max_s=6.0)
    assert res.completed and res.grip_feedback == "gripper_force" and runner.online_tactile is None
    assert not [c for c in calls if c.startswith("tactile.")], calls
    assert len(fed) >= len(gripper_force) - 1 > 5
    for (normal, shear), f in zip(fed, gripper_force):  # the controller's feedback is the gripper's reading
        assert np.all(normal == f) and np.all(np.asarray(shear) == 0)
    assert max(gripper_force) > 1.0  # it held the cup on that reading
    assert runner.release_rule.touch is False and runner.release_rule.carried_shear is None


# ----------------------------------------------------------------------------- a good policy succeeds


def test_the_runner_plans_with_the_lead_from_params(world):
    """Which chunk runs at which step is tests/deploy/test_planner.py's; here: the runner's planner
    takes deploy.horizon's lead, capped at half a chunk (4 actions at 2 per step: 1)."""
    from deploy.config import DeployParams, HorizonParams

    for lead in (1, 2):
        p = DeployParams(horizon=HorizonParams(replan_lead_steps=lead, max_lead_fraction=0.5))
        assert _runner(world, ScriptedPolicy(), set(), p).planner.lead == lead
    p = DeployParams(horizon=HorizonParams(replan_lead_steps=3, playback_speed=1.0, max_lead_fraction=0.5))
    planner = _runner(world, ScriptedPolicy(), set(), p, data_fps=20.0).planner
    assert (planner.lead, planner.stride) == (1, 2)
    with pytest.raises(ValueError, match="replan_lead_steps"):
        HorizonParams(replan_lead_steps=0)


def test_plan_grasp_centre_top_takes_the_handle_not_the_head():
    """centre: top: the xy of the cloud's top band (an upright handle on a wide head), where a
    circle fit of the whole cloud lands off the handle."""
    from deploy.grasp import plan_grasp
    from pipeline.tasks import GraspSpec

    rng = np.random.default_rng(0)
    head = np.c_[rng.uniform(0.0, 0.12, 2000), rng.uniform(-0.01, 0.01, 2000), rng.uniform(0.0, 0.03, 2000)]
    a = rng.uniform(np.pi, 2 * np.pi, 400)
    handle = np.c_[0.03 + 0.006 * np.cos(a), 0.006 * np.sin(a), rng.uniform(0.03, 0.14, 400)]
    pts = np.r_[head, handle]
    on_top = plan_grasp(pts, GraspSpec(centre="top", below_top_m=0.05)).T_world_grasp[:3, 3]
    fitted = plan_grasp(pts, GraspSpec(below_top_m=0.05)).T_world_grasp[:3, 3]
    assert np.linalg.norm(on_top[:2] - [0.03, 0.0]) < 0.006
    assert np.linalg.norm(fitted[:2] - [0.03, 0.0]) > 0.01
    with pytest.raises(ValueError, match="grasp.centre"):
        GraspSpec(centre="middle")
