"""`ocra bench deploy`: control-step time of the deploy loop with stereo + classical perception.

One step = read both cameras and both tactile pads -> stereo depth + classical masks with
tracking + clouds, and beside them the pads' DIS flow and force U-Net -> the next target of the
plan (the next chunk predicted meanwhile in a low-priority process) -> safety -> robot
command, timed by deploy.runner.Runner itself on a simulated Stack trial (simulator stepping and
rendering are outside the timed step, as a real robot's are; so are the approach, the grasp and
the release with its retreat, which are phases, not control steps). The loop keeps
``deploy.rate_hz`` in wall time (SimClock ``real_time``: a hardware loop's pace, so the
background prediction gets what is left of each period); ``OCRA_BENCH_PACE=0`` runs it as fast
as the simulator allows (then the simulator's stepping takes that slack, and chunks are late).

The policy is the frozen export models/stack/frozen/ours when it exists, else a randomly
initialised policy of the default config without tactile input (``policy_source`` says
which), loaded as the frozen programs (ocra_policy.frozen), or as the eager policy with
OCRA_BENCH_EAGER=1; ``policy_load_s`` is its load time in this process (the first load also
imports torch.export's deserialiser), ``policy_frozen_bytes`` what the frozen runtime reads and
``policy_folder_bytes`` the whole export folder. Torch threads: 1 (the loop is sequential; on 2
shared cores more threads only contend) unless OCRA_BENCH_THREADS says otherwise. ``*_cpu_ms_*``: the same steps in this process's CPU
time (the prediction worker's included), the figure to compare on a busy machine.

The loop is params.yaml's ``deploy`` section; ``OCRA_BENCH_SET="deploy.horizon.replan_lead_steps=1"``
(comma-separated dotted keys, YAML values) times another one in the same machine state.
``prediction_wait_ms_p95``: how long a control step waited for a prediction (a step that splices
a chunk that is still running, or predicts synchronously: the first step of each trial, whose
wait is ``trial_start_wait_ms_p50``); ``late_chunk_steps``: the other steps that waited > 5 ms.
``perceive_<part>_ms_p50``: the online perception's parts per step (stereo depth, masks,
clouds; the pads' DIS flow and force U-Net, both pads together).
"""

from __future__ import annotations

import os
import tempfile
import time
from pathlib import Path

import numpy as np

FROZEN = Path("models") / "stack" / "frozen" / "ours"


def bench_deploy(quick: bool = False) -> dict:
    import torch

    from deploy.evaluation_params import EvaluateParams
    from deploy.policy_files import load_frozen
    from ocra_policy.frozen import export_bytes
    from ocra_policy.random_export import write_random_policy
    from stages.evaluate import run_trial

    torch.set_num_threads(int(os.environ.get("OCRA_BENCH_THREADS", "1")))
    deploy_params = _deploy_params(os.environ.get("OCRA_BENCH_SET", ""))
    paced = os.environ.get("OCRA_BENCH_PACE", "1") != "0"  # the loop at deploy.rate_hz in wall time
    with tempfile.TemporaryDirectory() as tmp:
        if (FROZEN / "config.json").is_file():
            folder, source = FROZEN, f"frozen export {FROZEN}"
        else:
            folder, source = write_random_policy(Path(tmp) / "ours"), \
                "randomly initialised default config (object cloud + state, no tactile)"
        eager = os.environ.get("OCRA_BENCH_EAGER") == "1"  # the eager policy instead of the frozen programs
        t_load = time.perf_counter()
        policy = load_frozen(folder, eager=eager)
        load_s, sizes = time.perf_counter() - t_load, export_bytes(folder)
        force_model = None
        if policy.config.uses_tactile:
            from deploy.perception_online import force_model_or_none

            force_model = force_model_or_none()
        ev = EvaluateParams(trials=1, max_trial_s=4.0 if quick else 12.0, video=False)
        want, trials = (15 if quick else 60), []
        for i in range(6):  # a random policy may trip a safety stop early: collect enough steps
            trials.append(run_trial("stack", policy, 100_000 + i, ev, deploy_params, force_model=force_model,
                                    real_time=paced))
            if sum(t["steps"] for t in trials) >= want:
                break
    step = np.concatenate([t["step_ms"] for t in trials])
    cpu = np.concatenate([t["step_cpu_ms"] for t in trials])
    perc = np.concatenate([t["perceive_ms"] for t in trials])
    pol = np.concatenate([t["policy_ms"] for t in trials])
    wait = np.concatenate([t["prediction_wait_ms"] for t in trials])
    fig = {"control_step_ms_p50": _p(step, 50), "control_step_ms_p95": _p(step, 95),
           "control_step_cpu_ms_p50": _p(cpu, 50), "control_step_cpu_ms_p95": _p(cpu, 95),
           "prediction_wait_ms_p95": _p(wait, 95), "prediction_wait_ms_max": _p(wait, 100),
           "steps_waiting_over_5ms": int((wait > 5.0).sum()),
           # each trial's first step predicts its first chunk synchronously: the start, not a late chunk
           "trial_start_wait_ms_p50": _p(np.array([t["prediction_wait_ms"][0] for t in trials
                                                   if t["prediction_wait_ms"]]), 50),
           "late_chunk_steps": int(sum((np.asarray(t["prediction_wait_ms"][1:]) > 5.0).sum() for t in trials)),
           "perceive_ms_p50": _p(perc, 50), "policy_predict_ms_p50": _p(pol, 50)}
    parts = trials[0]["perceive_parts_ms"]
    for part in parts:
        fig[f"perceive_{part}_ms_p50"] = _p(np.concatenate([t["perceive_parts_ms"][part] for t in trials]), 50)
    fig.update({"replan_lead_steps": deploy_params.horizon.replan_lead_steps, "torch_threads": torch.get_num_threads(),
                "steps": int(len(step)), "trials": len(trials),
                "paced_at_rate_hz": deploy_params.rate_hz if paced else None, "policy_source": source,
                "grip_feedback": trials[0]["grip_feedback"], "load_average_1min": os.getloadavg()[0],
                "policy_runtime": "eager" if eager else "frozen", "policy_load_s": load_s,
                "policy_frozen_bytes": sizes["frozen_bytes"], "policy_folder_bytes": sizes["folder_bytes"]})
    return fig


def _deploy_params(settings: str):
    """params.yaml's deploy section with `key=value,key=value` dotted overrides (YAML values)."""
    import yaml

    from pipeline.config import load_section

    pairs = [kv.split("=", 1) for kv in settings.split(",") if kv.strip()]
    if any(len(kv) != 2 for kv in pairs):
        raise ValueError(f"OCRA_BENCH_SET: expected key=value[,key=value], got {settings!r}")
    return load_section("deploy", overrides={k.strip(): yaml.safe_load(v) for k, v in pairs} or None)


def _p(x, q):
    return float(np.percentile(x, q)) if len(x) else None
