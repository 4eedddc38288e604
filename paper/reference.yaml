# The paper's numbers and the layout of the reproduction report (`make paper`, docs/paper.md).
#
# Every `paper:` is the paper's success rate as a fraction. Only the numbers our issue texts quote
# are filled in; `paper: null` means "not given in our reference", never zero and never a guess.
# The paper's Proc. Fail. / Out. Fail. columns are not in our reference: the report shows ours.
#
# A row reads `variant` from the metrics file `metrics` ({variant: {success, process_failure,
# outcome_failure, trials, split, ci95}}, what stages/evaluate.py writes) and its trials'
# reasons from `trials` (default: metrics/<folder>/<name>.json -> reports/<folder>/<name>/<variant>/trials.json).
# `row` names the row inside its table (the claim refers to it); `title` defaults to the
# variant's title. `depth_backend` is the depth the row's run must use; left out, it is
# params.yaml depth.backend (the default stands in for the paper's VGGT). `evidence` (optional):
# [{what, metrics, key}], measured figures (a metrics file and a dotted key in it) the report
# quotes beside the row where it differs from the paper or breaks the claim.
# A claim: on each task (or the `tasks` listed), row `better` has a higher success rate than
# each of the rows `worse`.
schema: ocra.paper_reference/1
tables:
  - key: table_1
    title: "Table I: vision-only tasks"
    columns: [success, process_failure, outcome_failure]
    claim: {text: "Ours ahead of both baselines on every task", better: ours, worse: [dp_rgb, dp_wo_oc]}
    rows:
      - {task: stack, row: ours, variant: ours, metrics: metrics/evaluate/stack.json, paper: null}
      - {task: stack, row: dp_rgb, variant: dp_rgb, metrics: metrics/evaluate/stack.json, paper: null}
      - {task: stack, row: dp_wo_oc, variant: dp_wo_oc, metrics: metrics/evaluate/stack.json, paper: null}
      - {task: scoop, row: ours, variant: ours, metrics: metrics/evaluate/scoop.json, paper: 0.70}
      - {task: scoop, row: dp_rgb, variant: dp_rgb, metrics: metrics/evaluate/scoop.json, paper: null}
      - {task: scoop, row: dp_wo_oc, variant: dp_wo_oc, metrics: metrics/evaluate/scoop.json, paper: null}
      - {task: pour, row: ours, variant: ours, metrics: metrics/evaluate/pour.json, paper: 0.70}
      - {task: pour, row: dp_rgb, variant: dp_rgb, metrics: metrics/evaluate/pour.json, paper: null}
      - {task: pour, row: dp_wo_oc, variant: dp_wo_oc, metrics: metrics/evaluate/pour.json, paper: null}
      - {task: sweep, row: ours, variant: ours, metrics: metrics/evaluate/sweep.json, paper: 1.00}
      - {task: sweep, row: dp_rgb, variant: dp_rgb, metrics: metrics/evaluate/sweep.json, paper: null}
      - {task: sweep, row: dp_wo_oc, variant: dp_wo_oc, metrics: metrics/evaluate/sweep.json, paper: null}

  - key: table_2
    title: "Table II: visuo-tactile tasks"
    columns: [success]
    claim: {text: "Ours ahead of Ours w/o tactile on each task", better: ours, worse: [ours_wo_tactile]}
    rows:
      - {task: fragile_cup, row: ours, variant: ours, metrics: metrics/evaluate/fragile_cup.json, paper: 0.90}
      - {task: fragile_cup, row: ours_wo_tactile, variant: ours_wo_tactile, metrics: metrics/evaluate/fragile_cup.json, paper: 0.60}
      - {task: weight_sort, row: ours, variant: ours, metrics: metrics/evaluate/weight_sort.json, paper: 0.90}
      - {task: weight_sort, row: ours_wo_tactile, variant: ours_wo_tactile, metrics: metrics/evaluate/weight_sort.json, paper: 0.30}
      - {task: texture_sort, row: ours, variant: ours, metrics: metrics/evaluate/texture_sort.json, paper: 0.90}
      - {task: texture_sort, row: ours_wo_tactile, variant: ours_wo_tactile, metrics: metrics/evaluate/texture_sort.json, paper: 0.30}

  - key: table_3
    title: "Table III: tactile ablations on Texture Sort (and, beyond the paper, Weight Sort)"
    columns: [success, process_failure, outcome_failure]
    claim: {text: "Ours ahead of both ablations", better: ours, worse: [ours_wo_pretrain, ours_wo_fusion]}
    rows:
      - {task: texture_sort, row: ours, variant: ours, metrics: metrics/evaluate/texture_sort.json, paper: 0.90}
      - {task: texture_sort, row: ours_wo_pretrain, variant: ours_wo_pretrain, metrics: metrics/evaluate/texture_sort.json, paper: 0.30}
      - {task: texture_sort, row: ours_wo_fusion, variant: ours_wo_fusion, metrics: metrics/evaluate/texture_sort.json, paper: 0.30}
      # beyond the paper's table: the same two ablations on Weight Sort (our issue asks for both tasks)
      - {task: weight_sort, row: ours, variant: ours, metrics: metrics/evaluate/weight_sort.json, paper: null}
      - {task: weight_sort, row: ours_wo_pretrain, variant: ours_wo_pretrain, metrics: metrics/evaluate/weight_sort.json, paper: null}
      - {task: weight_sort, row: ours_wo_fusion, variant: ours_wo_fusion, metrics: metrics/evaluate/weight_sort.json, paper: null}

  - key: view_generalisation
    title: "View generalisation: Stack, one camera replaced at test time by a novel view"
    columns: [success]
    rows:
      - {task: stack, row: ours_novel_view, variant: ours, title: "Ours, novel view",
         metrics: metrics/paper/view_generalisation.json, trials: reports/paper/view_generalisation/stack/ours/trials.json,
         paper: 1.00, paper_trials: 10}
      # the same frozen policy, perceiving online with the depth sensor's frames: a depth that
      # works in any view, as the paper's VGGT does (stereo needs a pair it can rectify)
      - {task: stack, row: ours_novel_view_sensor, variant: "ours@sensor", title: "Ours, novel view, online sensor depth",
         metrics: metrics/paper/view_generalisation.json,
         trials: "reports/paper/view_generalisation/stack/ours@sensor/trials.json",
         depth_backend: "sensor (online only; trained on stereo)", paper: 1.00, paper_trials: 10}
      # beyond the paper's table: the sensor's frames with stereo in their holes (depth.backend fused)
      - {task: stack, row: ours_novel_view_fused, variant: "ours@fused", title: "Ours, novel view, online fused depth",
         metrics: metrics/paper/view_generalisation.json,
         trials: "reports/paper/view_generalisation/stack/ours@fused/trials.json",
         depth_backend: "fused (online only; trained on stereo)", paper: null}

  - key: depth
    title: "Depth analysis (the paper's Table VI): sensor depth against the default depth"
    columns: [success]
    # the paper: Stack drops to 0.60 with single-view sensor depth, Texture Sort from 0.90 to 0.50 with bi-view
    claim: {text: "the default depth ahead of sensor depth on both tasks", better: default_depth,
            worse: [sensor_depth]}
    rows:
      # evidence: the perception figures the report quotes where a row differs
      - {task: stack, row: default_depth, variant: ours, title: "Ours, default depth",
         metrics: metrics/evaluate/stack.json, paper: null,
         evidence: [{what: "depth error on the cup (mm, median)", metrics: metrics/depth/stack.json, key: object_median_abs_err_mm},
                    {what: "cup pixels with depth", metrics: metrics/depth/stack.json, key: object_valid_fraction},
                    {what: "cup cloud chamfer to the true surface (mm)", metrics: metrics/clouds/stack.json, key: chamfer_mm}]}
      - {task: stack, row: sensor_depth, variant: ours, title: "Ours, single-view sensor depth",
         metrics: metrics/evaluate/stack_single_view.json, depth_backend: "sensor, cam0 alone (tasks.stack_single_view)",
         paper: 0.60,
         evidence: [{what: "depth error on the cup (mm, median)", metrics: metrics/depth/stack_single_view.json,
                     key: object_median_abs_err_mm},
                    {what: "cup pixels with depth", metrics: metrics/depth/stack_single_view.json, key: object_valid_fraction},
                    {what: "cup cloud chamfer to the true surface (mm)", metrics: metrics/clouds/stack_single_view.json,
                     key: chamfer_mm}]}
      - {task: texture_sort, row: default_depth, variant: ours, title: "Ours, default depth",
         metrics: metrics/evaluate/texture_sort.json, paper: 0.90,
         evidence: [{what: "depth error on the front prism (mm, median)", metrics: metrics/depth/texture_sort.json,
                     key: object_median_abs_err_mm},
                    {what: "prism cloud chamfer to the true surface (mm)", metrics: metrics/clouds/texture_sort.json,
                     key: chamfer_mm}]}
      - {task: texture_sort, row: sensor_depth, variant: ours, title: "Ours, bi-view sensor depth",
         metrics: metrics/evaluate/texture_sort_sensor.json,
         depth_backend: "sensor, both views (tasks.texture_sort_sensor)", paper: 0.50,
         evidence: [{what: "depth error on the front prism (mm, median)", metrics: metrics/depth/texture_sort_sensor.json,
                     key: object_median_abs_err_mm},
                    {what: "prism cloud chamfer to the true surface (mm)", metrics: metrics/clouds/texture_sort_sensor.json,
                     key: chamfer_mm}]}
