# The paper's analyses beyond the task tables, run by `make paper` after the main pipeline
# (docs/paper.md). Kept out of the root dvc.yaml so `make demo` (`dvc repro`) stays the quick
# tour; every stage runs from the repository root (wdir: ..) and reads params.yaml there.
vars:
  - ../params.yaml

stages:
  # Stack's frozen policy on the evaluate split's trials, one camera replaced by a novel view
  view_generalisation:
    wdir: ..
    cmd: python -m stages.evaluate --task ${paper.view_generalisation.task} --view-generalisation
    deps:
      - models/${paper.view_generalisation.task}/frozen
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
      - tasks.${paper.view_generalisation.task}
      - paper.view_generalisation
      - evaluate
      - deploy
      - simulate
      - depth
      - masks
      - clouds
      - tactile_sensor
      - tactile_flow
      - tactile_forces
    outs:
      # the trials and videos in DVC's cache; the report that lists each failure in git, beside
      # the metrics, as evaluate's (reports/paper.md reads its reasons from it on a clone without the cache)
      - reports/paper/view_generalisation/${paper.view_generalisation.task}
      - reports/paper/view_generalisation/${paper.view_generalisation.task}.md:
          cache: false
    metrics:
      - metrics/paper/view_generalisation.json:
          cache: false

  # reports/paper.md: every table of the paper, each cell beside the paper's number
  # (paper/reference.yaml) with its 95 % interval, trials and the measured failure reasons
  paper:
    wdir: ..
    cmd: python -m stages.paper
    deps:
      - paper/reference.yaml
      - stages/paper.py
      - pipeline/paper
      - pipeline/stats.py
      - metrics/evaluate
      - metrics/depth     # the reference's `evidence` figures
      - metrics/clouds
      - metrics/paper/view_generalisation.json
      - reports/evaluate
      - reports/paper/view_generalisation
    params:
      - tasks
      - depth.backend
      - paper
    outs:
      - reports/paper.md:
          cache: false
      - reports/paper.png:
          cache: false
    metrics:
      - metrics/paper.json:
          cache: false
