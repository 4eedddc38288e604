# The DAG (docs/stages.md). Every stage fans out over the tasks in params.yaml, never over episodes.
# Per-episode outputs are `persist: true`: DVC keeps them when their stage re-runs and the stage
# re-does only new or changed episodes (their manifests say which); such stages skip the run-cache
# (docs/scale.md).
stages:
  simulate:
    foreach: ${tasks}
    do:
      cmd: python -m stages.simulate --task ${key}
      deps:
        - sim
        - stages/simulate.py
        - stages/common.py
        - pipeline/__init__.py
        - pipeline/formats.py
        - pipeline/video.py
        - pipeline/geometry
        - ${item.source}   # `sim` for a simulated task, else the folder of recordings
      params:
        - tasks.${key}
        - simulate
        - tactile_sensor
      outs:
        - data/raw/${key}:
            persist: true   # adding episodes simulates only the new ones (stages/simulate.py)

  depth:
    foreach: ${tasks}
    do:
      cmd: python -m stages.depth --task ${key}
      deps:
        - data/raw/${key}
        - stages/depth.py
        - stages/common.py
        - pipeline/depth
        - pipeline/geometry
        - pipeline/store.py
        - pipeline/__init__.py
        - pipeline/formats.py
        - pipeline/video.py
      params:
        - depth
        - tasks.${key}   # its `params:` (per-task perception overrides)
      outs:
        - data/depth/${key}:
            persist: true
      metrics:
        - metrics/depth/${key}.json:
            cache: false

  masks:
    foreach: ${tasks}
    do:
      cmd: python -m stages.masks --task ${key}
      deps:
        - data/raw/${key}
        - stages/masks.py
        - stages/common.py
        - pipeline/masks
        - pipeline/store.py
        - pipeline/__init__.py
        - pipeline/formats.py
        - pipeline/geometry
        - pipeline/video.py
      params:
        - masks
        - tasks.${key}   # its `params:` (per-task perception overrides)
      outs:
        - data/masks/${key}:
            persist: true
      metrics:
        - metrics/masks/${key}.json:
            cache: false

  clouds:
    foreach: ${tasks}
    do:
      cmd: python -m stages.clouds --task ${key}
      deps:
        - data/raw/${key}
        - data/depth/${key}
        - data/masks/${key}
        - stages/clouds.py
        - stages/common.py
        - pipeline/clouds
        - pipeline/geometry
        - pipeline/__init__.py
        - pipeline/depth
        - pipeline/formats.py
        - pipeline/video.py
      params:
        - clouds
        - tasks.${key}   # its `params:` (per-task perception overrides)
      outs:
        - data/clouds/${key}:
            persist: true
      metrics:
        - metrics/clouds/${key}.json:
            cache: false

  trajectories:
    foreach: ${tasks}
    do:
      cmd: python -m stages.trajectories --task ${key}
      deps:
        - data/raw/${key}
        - data/clouds/${key}
        - stages/trajectories.py
        - stages/common.py
        - pipeline/registration
        - pipeline/__init__.py
        - pipeline/formats.py
        - pipeline/geometry
        - pipeline/video.py
      params:
        - trajectories
        - tasks.${key}   # its `params:` (per-task perception overrides)
      outs:
        - data/trajectories/${key}:
            persist: true
      metrics:
        - metrics/trajectories/${key}.json:
            cache: false

  # truth-free figures a recorded task can be judged by (docs/own-task.md): valid depth on the
  # object, how often the masks see it, the registration's residual and failed steps
  quality:
    foreach: ${tasks}
    do:
      cmd: python -m stages.quality --task ${key}
      deps:
        - data/raw/${key}
        - data/depth/${key}
        - data/masks/${key}
        - data/trajectories/${key}
        - stages/quality.py
        - pipeline/quality.py
        - pipeline/formats.py
        - pipeline/geometry
        - pipeline/video.py
      params:
        - quality
      outs:
        - reports/quality/${key}.md:
            cache: false
      metrics:
        - metrics/quality/${key}.json:
            cache: false

  # reports/rigs.md: each world's stage figures on every rig a task runs it on (stack,
  # stack_converging, stack_randomised), beside perception's targets on any rig (docs/sim.md)
  rigs:
    cmd: python -m stages.rigs
    deps:
      - stages/rigs.py
      - pipeline/rigs.py
      - pipeline/tasks.py
      - metrics/depth
      - metrics/masks
      - metrics/clouds
      - metrics/trajectories
      - metrics/evaluate
    params:
      - tasks
      - depth.backend
    outs:
      - reports/rigs.md:
          cache: false
    metrics:
      - metrics/rigs.json:
          cache: false

  # ---------------------------------------------------------------- tactile prior
  tactile_corpus:
    cmd: python -m stages.tactile_corpus
    deps:
      - sim/tactile
      - stages/tactile_corpus.py
      - pipeline/geometry/se3.py
      - pipeline/tactile/config.py
      - pipeline/tactile/flow.py
    params:
      - tactile_corpus
      - tactile_sensor
    outs:
      - data/tactile_corpus
    metrics:
      - metrics/tactile/corpus.json:
          cache: false

  tactile_force_model:
    cmd: python -m stages.tactile_force_model
    deps:
      - data/tactile_corpus
      - stages/tactile_force_model.py
      - pipeline/tactile
    params:
      - tactile_force_model
    outs:
      - models/tactile_force
    metrics:
      - metrics/tactile/force_model.json:
          cache: false

  tactile_pretrain:
    cmd: python -m stages.tactile_pretrain
    deps:
      - data/tactile_corpus
      - stages/tactile_pretrain.py
      - ocra_train/tactile_pretrain.py
      - ocra_train/checkpoint.py
      - ocra_policy/models/tactile_vit.py
      - ocra_policy/weights.py
      - pipeline/tactile/config.py
    params:
      - tactile_pretrain
    outs:
      - models/tactile_encoder
    metrics:
      - metrics/tactile/pretrain.json:
          cache: false

  tactile_flow:
    foreach: ${tasks}
    do:
      cmd: python -m stages.tactile_flow --task ${key}
      deps:
        - data/raw/${key}
        - stages/tactile_flow.py
        - stages/common.py
        - pipeline/tactile
        - pipeline/__init__.py
        - pipeline/formats.py
        - pipeline/geometry
        - pipeline/video.py
      params:
        - tactile_flow
      outs:
        - data/tactile_flow/${key}:
            persist: true
      metrics:
        - metrics/tactile/flow_${key}.json:
            cache: false

  tactile_forces:
    foreach: ${tasks}
    do:
      cmd: python -m stages.tactile_forces --task ${key}
      deps:
        - data/raw/${key}
        - data/tactile_flow/${key}
        - models/tactile_force
        - stages/tactile_forces.py
        - stages/common.py
        - pipeline/tactile
        - pipeline/__init__.py
        - pipeline/formats.py
        - pipeline/geometry
        - pipeline/video.py
      params:
        - tactile_forces
      outs:
        - data/tactile_forces/${key}:
            persist: true
      metrics:
        - metrics/tactile/forces_${key}.json:
            cache: false

  weight_separation:
    cmd: python -m stages.tactile_forces --task weight_sort --separation
    deps:
      - data/tactile_forces/weight_sort
      - stages/tactile_forces.py
      - stages/common.py
      - pipeline/__init__.py
      - pipeline/formats.py
      - pipeline/geometry
      - pipeline/tactile
      - pipeline/video.py
    metrics:
      - metrics/tactile/weight_separation.json:
          cache: false

  # ---------------------------------------------------------------- policy
  dataset:
    foreach: ${tasks}
    do:
      cmd: python -m stages.dataset --task ${key}
      deps:
        - data/raw/${key}
        - data/clouds/${key}
        - data/trajectories/${key}
        - data/tactile_forces/${key}
        - stages/dataset.py
        - ocra_train/dataset.py
        - ocra_train/windows.py
        - ocra_train/config.py
        - ocra_policy/config.py
        - ocra_policy/observation.py
        - ocra_policy/normalize.py
        - pipeline/actions.py
        - pipeline/formats.py
        - pipeline/geometry
        - pipeline/registration
        - pipeline/video.py
      params:
        - dataset
        - tasks.${key}
      outs:
        - data/dataset/${key}.zarr
      metrics:
        - metrics/dataset/${key}.json:
            cache: false

  train:
    foreach: ${tasks}
    do:
      cmd: python -m stages.train --task ${key}
      deps:
        - data/dataset/${key}.zarr
        - models/tactile_encoder
        - stages/train.py
        - ocra_train
        - ocra_policy
        - pipeline/actions.py
        - pipeline/formats.py
        - pipeline/geometry
        - pipeline/registration
        - pipeline/video.py
      params:
        - policy
        # train's keys one by one, so that a variant added to one task's list re-runs that task alone
        # (tests/stages/test_stage_params.py checks every TrainParams field is here)
        - train.seed
        - train.steps
        - train.batch_size
        - train.lr
        - train.alpha_lr_scale
        - train.weight_decay
        - train.warmup_steps
        - train.ema_power
        - train.ema_max_decay
        - train.checkpoint_every
        - train.log_every
        - train.val_every
        - train.eval_stride
        - train.threads
        - train.workers
        - train.nproc
        - train.mirror_x
        - train.keyframe_repeat
        - train.keyframe_quantile
        - train.variants.${key}
      outs:
        - models/${key}/train:
            persist: true
      metrics:
        - metrics/train/${key}.json:
            cache: false
      plots:
        - plots/train/${key}:
            cache: false

  export:
    foreach: ${tasks}
    do:
      cmd: python -m stages.export --task ${key}
      deps:
        - models/${key}/train
        - stages/export.py
        - ocra_train/export.py
        - ocra_policy
        - pipeline/actions.py
        - pipeline/formats.py
        - pipeline/geometry
      params:
        - export
      outs:
        - models/${key}/frozen

  export_lerobot:
    foreach: ${tasks}
    do:
      cmd: python -m stages.export_lerobot --task ${key}
      deps:
        - data/raw/${key}
        - data/dataset/${key}.zarr
        - data/tactile_forces/${key}
        - stages/export_lerobot.py
        - ocra_train/lerobot_export.py
        - ocra_policy/observation.py
        - pipeline/lerobot.py
        - pipeline/actions.py
        - pipeline/formats.py
        - pipeline/geometry
      params:
        - export_lerobot
      outs:
        - data/lerobot/${key}
      metrics:
        - metrics/export/${key}.json:
            cache: false

  evaluate:
    foreach: ${tasks}
    do:
      cmd: python -m stages.evaluate --task ${key}
      deps:
        - models/${key}/frozen
        - models/tactile_force
        - stages/evaluate.py
        - deploy
        - ocra_policy
        - ocra_train/config.py
        - pipeline/actions.py
        - pipeline/formats.py
        - pipeline/geometry
        - pipeline/video.py
        - pipeline/depth
        - pipeline/masks
        - pipeline/clouds
        - pipeline/tactile
        - pipeline/stats.py
        - sim
      params:
        - tasks.${key}
        - evaluate
        - deploy
        - simulate
        - depth
        - masks
        - clouds
        - tactile_sensor
        - tactile_flow
        - tactile_forces
        - train.variants.${key}   # its own task's list only: adding a variant to one task re-runs that task alone
      outs:
        - reports/evaluate/${key}
        - reports/evaluate/${key}.md:
            cache: false
      metrics:
        - metrics/evaluate/${key}.json:
            cache: false
