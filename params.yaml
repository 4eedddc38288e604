# Every stage's parameters, one section per stage (validated: `ocra params check`;
# `ocra params defaults` prints the built-in defaults). Swap a backend with e.g.
#   dvc exp run -S depth.backend=sensor        # truth | sensor | stereo | vggt | fused
#   dvc exp run -S masks.backend=grounded_sam2 # truth | classical | grounded_sam2
#   dvc exp run -S trajectories.method=kiss_icp
#   dvc exp run -S policy.obs=scene_cloud      # the paper's variants: see docs/policy.md
# and compare with `dvc metrics diff`.

tasks:
  # One entry per task (pipeline/tasks.py, docs/own-task.md). source: sim (simulated
  # demonstrations from the world sim/tasks/<world>.py, default the task's name) or a path to
  # your own recordings in the raw format. The rest is the robot-side definition deploy reads:
  # the detector's prompts (a simulated task's must equal its world's), how the dataset labels
  # rotation (registered | yaw | none), the grasp relative to the perceived object, the release rule
  # (set_down | policy_force | hold).
  stack:
    source: sim
    episodes: 12
    seed: 0
    prompts: {manipulated: red cup, context: [brown box]}
    rotation: none   # the cup is carried upright: registering the symmetric cup only adds tilt
    grasp: {approach: top, below_top_m: 0.035, pregrasp_m: 0.10, min_height_m: 0.03}
    release: set_down
  weight_sort:
    source: sim
    episodes: 24
    seed: 1000
    prompts: {manipulated: red cup, context: [white tray, black tray]}
    rotation: none
    grasp: {approach: top, below_top_m: 0.035, pregrasp_m: 0.10, min_height_m: 0.03}
    release: set_down
  sweep:
    source: sim
    # 40 tried in stop 39 (held-out push travel 0.72 -> 1.03, tools/carry_probe.py): val 6, 4 and
    # 0 of 20 over three training runs against 4 of 20, so not taken (docs/status.md, stop 39)
    episodes: 16
    seed: 2000
    prompts: {manipulated: brown broom, context: [red block, white marker]}
    rotation: yaw   # the head's heading is the task; its tilt about the thin head the clouds can't fix
    heading_period_deg: 180   # the two-faced head looks the same turned half round
    # on the handle: its top 3 cm give the xy (a circle fit would take in the head), 5 cm under
    # its top, but no lower than 8 cm over the table, where the palm clears the handle's top (the
    # online cloud misses the thin top, and a grasp at 6 cm pressed the palm on it on val); the
    # round handle takes any yaw (the head's heading is the policy's to set)
    grasp: {approach: top, centre: top, top_band_m: 0.03, below_top_m: 0.05, pregrasp_m: 0.10,
            min_height_m: 0.08, offset_m: [0, 0, 0], yaw_deg: 0}
    release: hold          # a tool task: the broom stays in hand, the trial ends with the motion
    # the 2-3 px wide handle: the shared 1 px mask erosion strips it, leaving the head bar alone
    params: {clouds.mask_erode_px: 0}
  scoop:
    source: sim
    episodes: 40
    seed: 5000
    prompts: {manipulated: brown scoop, context: [red ball, white plate]}
    # none: the registered rotation labels are 7-8 deg off the truth (median over episodes,
    # mostly about z: the flat base leaves point-to-plane ICP free to turn in its plane). On val
    # with 16 demonstrations registered and none both gave 0 of 10 (registered swung the scoop
    # about); the 40-demonstration default was tried with none only, 1 of 10 (docs/status.md)
    rotation: none
    # on the handle as Sweep's broom (the same handle height: the palm clears its top)
    grasp: {approach: top, centre: top, top_band_m: 0.03, below_top_m: 0.05, pregrasp_m: 0.10,
            min_height_m: 0.08, offset_m: [0, 0, 0], yaw_deg: 0}
    release: hold          # a tool task: the scoop stays in hand, the trial ends with the motion
    # the 2 mm walls and the 12 mm handle: no mask erosion, as Sweep's handle
    params: {clouds.mask_erode_px: 0}
  pour:
    source: sim
    episodes: 24
    seed: 6000
    prompts: {manipulated: brown teapot, context: [red cup]}
    # registered: the pour is a 80-100 deg tilt; rotation is the task (the pot is one-sided)
    rotation: registered
    # on the handle as the broom's and the scoop's: its top 12 mm give the xy (it stands 53 mm
    # over the rim; the spout's sides 20 mm), 40 mm under its top; yaw 90: the fingers close
    # along y, across the pot's handle-to-spout line (the pot pours along x, across the view)
    grasp: {approach: top, centre: top, top_band_m: 0.012, below_top_m: 0.04, pregrasp_m: 0.10,
            min_height_m: 0.05, offset_m: [0, 0, 0], yaw_deg: 90}
    release: hold          # the robot keeps the pot: the trial ends with the motion
    # the 14 mm handle and 4 mm walls: no mask erosion, as the other tools. The labels are the
    # registered (frame-to-model) track itself: on the 24 demonstrations its turn is 4.2 deg off
    # the truth (median over episodes, max 9.4) and a body point 3.8 mm (max 9.1); the shared
    # cleaning bridged 179 steps of the 80-100 deg tilt as faults (18.0 deg off, max 44), the
    # centroid anchor moved the body point 17-19 mm (the visible part changes as the pot turns),
    # and the 5-step average across a registration's flip and back left one episode 65 deg off
    params: {clouds.mask_erode_px: 0, dataset.max_step_rotation_deg: 180.0, dataset.anchor_window: 0,
             dataset.smooth_steps: 1}
  fragile_cup:
    source: sim
    episodes: 16
    seed: 3000
    prompts: {manipulated: red paper cup, context: [pink box]}
    rotation: none   # the cup is carried upright, as in Stack
    # close_min_n 0: the grasp closes with the policy's own force (the shared 5 N floor crushed
    # every cup on val); deploy.force.min_n still holds
    grasp: {approach: top, below_top_m: 0.035, pregrasp_m: 0.10, min_height_m: 0.03, close_min_n: 0.0}
    release: set_down
  texture_sort:
    source: sim
    # 72, not 24: the first pick is the one touch decides, and 24 gave the training split 10 of
    # them (val, Ours: 1 of 10 trials with 24, 5 of 10 with 72; docs/status.md)
    episodes: 72
    seed: 4000
    prompts: {manipulated: front red prism, context: [white tray, black tray, back red prism]}
    rotation: none   # carried upright, like the cups
    # yaw 0: the fingers close along x, on the two flats the row turns to them (sim/tasks/texture_sort.py)
    # offset_m: the online cloud misses the far rim of a prism's top face, so the grasp lands towards
    # the cameras (-y) and the hexagon's 17.3 mm flat can run off the 24 mm pad, its imprint then
    # narrow. Stereo: 1.9 mm (median of 6 val grasps, `python tools/grasp_check.py --task
    # texture_sort --offset-y-mm 0`; docs/status.md, stop 44)
    grasp: {approach: top, below_top_m: 0.03, pregrasp_m: 0.10, min_height_m: 0.03, offset_m: [0.0, 0.002, 0.0]}
    release: set_down
    picks: 2         # a trial sorts both prisms, the front one first
  # the paper's depth analysis (Table VI): Stack's demonstrations and trials (the same world and
  # seeds), perceived through cam0 alone with its depth sensor, trained and tested that way
  stack_single_view:
    source: sim
    world: stack
    episodes: 12
    seed: 0
    prompts: {manipulated: red cup, context: [brown box]}
    rotation: none
    grasp: {approach: top, below_top_m: 0.035, pregrasp_m: 0.10, min_height_m: 0.03}
    release: set_down
    cameras: [cam0]
    params: {depth.backend: sensor}
  # the depth analysis's other row: Texture Sort's demonstrations and trials (the same world and
  # seeds) perceived through both cameras' depth sensors, trained and tested that way (Ours only)
  texture_sort_sensor:
    source: sim
    world: texture_sort
    episodes: 72
    seed: 4000
    prompts: {manipulated: front red prism, context: [white tray, black tray, back red prism]}
    rotation: none
    # offset_m: as texture_sort's, for this depth's own grasp bias: 5.0 mm towards the cameras (mean
    # of 12 val grasps; docs/status.md, stop 44). Every other grasp field is its world's (a test checks)
    grasp: {approach: top, below_top_m: 0.03, pregrasp_m: 0.10, min_height_m: 0.03, offset_m: [0.0, 0.005, 0.0]}
    release: set_down
    picks: 2
    params: {depth.backend: sensor}
  # Stack's world, demonstrations and trials on another rig, each stage's metrics per rig
  # (issue 19): the converging preset (docs/sim.md "Rig presets"), its trials on that rig ...
  stack_converging:
    source: sim
    world: stack
    episodes: 12
    seed: 0
    prompts: {manipulated: red cup, context: [brown box]}
    rotation: none
    grasp: {approach: top, below_top_m: 0.035, pregrasp_m: 0.10, min_height_m: 0.03}
    release: set_down
    params: {simulate.rig: converging}
  # ... and every demonstration on its own rig, lights, textures and clutter (simulate.randomise),
  # its trials on the nominal parallel rig and usual clutter the demonstrations never had
  stack_randomised:
    source: sim
    world: stack
    episodes: 12
    seed: 0
    prompts: {manipulated: red cup, context: [brown box]}
    rotation: none
    grasp: {approach: top, below_top_m: 0.035, pregrasp_m: 0.10, min_height_m: 0.03}
    release: set_down
    params: {simulate.randomise.rig: true, simulate.randomise.lights: true, simulate.randomise.textures: true,
      simulate.randomise.distractors: true}

# `make demo`, the quick tour, runs these tasks' stages and the shared ones they need
# (stages/demo_targets.py); `make paper` runs every task above
demo:
  tasks: [stack, weight_sort]

# Where each stage's per-episode work runs (docs/scale.md): local (a process pool, one worker per
# core) or ray (one Ray task per episode; ray.address: auto for a running cluster, unset to
# start one here). Same bytes either way, so no stage lists this section under `params:`.
executor:
  backend: local
  max_retries: 2        # ray: re-runs of an episode whose worker died before the stage fails naming it
  ray: {address: null, num_cpus: null}

simulate:
  fps: 20
  width: 224
  height: 224
  # per task (or one number); a task not named here: its world's DURATION_S. Sweep at 8 s, 40
  # demos (2 s of rest after the push, where 6 s leaves 0.25-0.5 s): 5 of 20 val trials against
  # 6 of 20 at 6 s, not taken (docs/status.md, stop 39)
  duration_s: {}
  physics_dt: 0.002
  fast_render: true
  distractors: [2, 3]
  weight_sort_white_side: left   # left | right | random (see docs/simulation.md)
  video: {crf: 16, pix_fmt: yuv444p, rgb_noise_std: 0.0}
  # the cameras: a preset of sim/config.py RIG_PRESETS (parallel: a 20 cm rectified pair;
  # converging: 23 degrees between the axes, 40 cm apart), or null with your own `cameras:`
  rig: parallel
  sensor_depth: {enabled: true, noise_std_mm_at_1m: 2.5, noise_correlated_fraction: 0.7, noise_correlation_px: 6.0,
    depth_unit_mm: 1.0, min_range_m: 0.4, max_range_m: 6.0, baseline_m: 0.095, edge_jump_m: 0.01, flying_pixel_prob: 0.35,
    edge_hole_prob: 0.25, dark_threshold: 0.1, dark_hole_prob: 0.7, specular_threshold: 0.97, specular_hole_prob: 0.8,
    dropout_prob: 0.002, hole_blob_px: 2.0}
  demonstrator:
    speed_scale: [0.9, 1.25]
    tremor_mm: [0.5, 1.2]
    timing_noise: 0.12
    grip_force_n: [5.0, 9.0]
    yaw_deg: [-30.0, 30.0]
    tilt_deg: 4.0
    aim_error_mm: 2.0
    place_error_mm: 8.0
tactile_sensor:
  enabled: true
  width: 320
  height: 240
  mm_per_px: 0.1
  field_downsample: 8
  gel: {thickness_mm: 2.5, shear_modulus_kpa: 50.0, poisson: 0.45, friction: 1.0, spread_frac: 0.5}
  particles:
    count: 4000
    depth_frac: [0.15, 0.6]
    focus_depth_frac: 0.35
    sigma_px: 0.9
    blur_px_per_frac: 1.6
    intensity: [110.0, 220.0]
  background: 18.0
  noise_std: 1.5
  drift_gain: 0.03
  drift_offset: 3.0
  drift_period_frames: 400.0
tactile_corpus:
  seed: 0
  n_pretrain: 50000
  n_force: 3000
  force_holdout_frac: 0.15
  grasp_frac: 0.25
  pretrain_size: 64
  ranges:
    classes: [sphere, edge, flat, cylinder, hex, oct]
    normal_n: [0.3, 15.0]
    shear_ratio: [0.0, 1.0]
    shear_modulus_rel: 0.03
    thickness_rel: 0.02
    poisson_abs: 0.005
    friction: [0.6, 1.4]
    sphere_radius_mm: [2.0, 15.0]
    cylinder_radius_mm: [4.0, 50.0]
    prism_across_flats_mm: 30.0
    tilt_deg: 3.0
    offset_mm: 6.0
    max_motion_px: 15.0
  block: 1000
depth:
  backend: stereo
  min_depth_m: 0.4
  max_depth_m: 1.4
  stereo:
    pairs: []
    mode: sgbm_3way
    colour: true
    block_size: 3
    p1_scale: 8
    p2_scale: 32
    uniqueness_ratio: 15
    speckle_window: 100
    speckle_range: 2
    pre_filter_cap: 31
    min_texture: 0.0
    full_texture: 3.0
    lr_check: true
    lr_max_diff_px: 1.0
    edge_max_jump_px: 0.0
    edge_radius_px: 3
    rectify_alpha: 1.0
    rectified_scale: 0.0
    min_valid_fraction: 0.1
  vggt: {checkpoint: models/vggt/model.safetensors, device: cpu, resolution: 518, frames_per_window: 4,
    min_confidence: 1.0}
  scale: {max_rotation_err_deg: 5.0, max_direction_err_deg: 10.0, mad_k: 3.0}
  fused: {max_disagreement_m: 0.0}   # backend fused: sensor depth, stereo in its holes (0: no cross-check)
masks:
  backend: classical
  classical:
    colours:
      red:
      - h: [170, 8]
        s: [110, 255]
        v: [50, 255]
      orange:
      - h: [8, 20]
        s: [140, 255]
        v: [140, 255]
      brown:
      - h: [5, 20]
        s: [140, 255]
        v: [25, 255]
      yellow:
      - h: [20, 35]
        s: [100, 255]
        v: [100, 255]
      green:
      - h: [36, 85]
        s: [60, 255]
        v: [35, 255]
      blue:
      - h: [95, 130]
        s: [80, 255]
        v: [35, 255]
      purple:
      - h: [130, 160]
        s: [60, 255]
        v: [35, 255]
      pink:
      - h: [155, 175]
        s: [40, 170]
        v: [150, 255]
      white:
      - h: [0, 179]
        s: [0, 45]
        v: [175, 255]
      grey:
      - h: [0, 179]
        s: [0, 35]
        v: [70, 175]
      gray:
      - h: [0, 179]
        s: [0, 35]
        v: [70, 175]
      black:
      - h: [0, 179]
        s: [0, 255]
        v: [0, 30]
    prototypes:
      red: [0, 200, 150]
      orange: [14, 220, 220]
      brown: [15, 150, 100]
      yellow: [28, 200, 200]
      green: [60, 180, 140]
      blue: [112, 180, 140]
      purple: [145, 150, 130]
      pink: [165, 100, 210]
      white: [0, 10, 230]
      grey: [0, 10, 120]
      gray: [0, 10, 120]
      black: [0, 20, 20]
    blur_px: 1
    open_px: 1
    close_px: 2
    min_area_px: 25
    search_margin_px: 10
    reacquire_margin_px: 40
    max_growth: 2.5
    lost_area_fraction: 0.1
    reacquire_area_fraction: 0.5
    background_threshold: 35
  grounded_sam2: {gdino_model: models/grounding-dino-tiny, sam2_model: models/sam2.1-hiera-tiny, box_threshold: 0.35,
    text_threshold: 0.25, mask_threshold: 0.0, device: cpu}
clouds:
  n_points: 1024
  manipulated_fraction: 0.5
  n_scene_points: 1024
  workspace_min: [-0.45, -0.35, 0.004]
  workspace_max: [0.45, 0.45, 0.5]
  voxel_size_m: 0.003
  scene_voxel_size_m: 0.008
  scene_stride: 2
  mask_erode_px: 1
  min_confidence: 0.6
  outlier_neighbors: 12
  outlier_std_ratio: 2.0
  min_object_points: 10
  scene_rgb: true
  fps_oversample: 3.0
  seed: 0
trajectories:
  method: icp_point_to_plane   # icp_point_to_plane | icp_point_to_point | kiss_icp
  max_correspondence_m: 0.01
  max_iterations: 60
  voxel_m: 0.0
  normal_radius_m: 0.01
  normal_max_nn: 30
  warm_start: true
  reference: model   # previous | keyframe | model (frame-to-model, no drift: docs/perception-masks-trajectories.md)
  model: {voxel_m: 0.002, max_points_per_voxel: 1, min_fitness_to_grow: 0.8, max_points: 20000, rotation_damping: 0.05}
  keyframe_min_fitness: 0.8
  kernel: {kind: huber, scale_m: 0.002}
  gate: {min_fitness: 0.6, max_inlier_rmse_m: 0.003, max_step_translation_m: 0.05, max_step_rotation_deg: 20.0,
    min_points: 30}
  global_registration: {voxel_m: 0.006, normal_radius_m: 0.015, feature_radius_m: 0.03, distance_threshold_m: 0.009,
    max_iterations: 20000, confidence: 0.9, seed: 0}
  kiss_icp: {voxel_m: 0.006, fixed_threshold_m: 0.01, max_points_per_voxel: 20, max_iterations: 500, convergence: 1.0e-05}
# truth-free limits a recorded task's perception is held to (stages/quality.py, docs/own-task.md)
quality: {min_object_depth_valid: 0.5, min_object_seen: 0.9, min_object_pixels: 50, min_cross_view_agreement: 0.9,
  cross_view_frame_stride: 3, max_inlier_rmse_mm: 3.0, max_flagged_step_fraction: 0.1}
tactile_flow: {preset: medium, finest_scale: 1, patch_size: null, patch_stride: null, gradient_descent_iterations: null,
  variational_refinement_iterations: null, use_mean_normalization: true, warm_start: true, loaded_threshold_px: 0.25,
  dtype: float32}
tactile_forces: {backend: unet, model_dir: models/tactile_force, analytic_path: models/tactile_force/analytic.json,
  batch_size: 16, dtype: float16, contact_threshold_n: 0.3, hold_normal_n: 1.0}
tactile_force_model: {seed: 0, epochs: 10, batch_size: 32, lr: 0.002, weight_decay: 0.0001, base_channels: 16,
  levels: 2, coords: true, features: physics, total_loss_weight: 1.0, field_samples: 16000, flow_noise_px: 0.03,
  threads: 2}
tactile_pretrain: {seed: 0, images: 24000, batch_size: 64, lr: 0.0015, warmup_frac: 0.05, weight_decay: 0.05,
  mask_ratio: 0.75, image_size: 64, patch_size: 8, embed_dim: 192, depth: 12, num_heads: 3, decoder_dim: 128,
  decoder_depth: 2, norm_pix_loss: false, noise_std: 0.02, checkpoint_every: 50, probe_train: 4000, probe_test: 2000,
  threads: 2}
# the labels' rotation mode is each task's (tasks.<task>.rotation)
dataset: {action: relative, val_fraction: 0.2, split_seed: 0, image_size: 84, n_points: 512, n_scene_points: 512,
  max_step_rotation_deg: 10.0, max_step_translation_m: 0.06, anchor_window: 9, smooth_steps: 5}
policy:
  obs: object_cloud
  tactile: pretrained
  fusion: resfilm
  resfilm_alpha: scalar
  tactile_encoder: models/tactile_encoder
  tactile_finetune: false
  tactile_obs_steps: 1
  # mean or grid4 (a 4 x 4 grid of the ViT's token means). Texture Sort, val seeds 104000-104009,
  # Ours, 10 trials each (docs/status.md, stop 37): grid4 4 of 10 at 1000 steps, 6 at 3000, 5 at
  # 3000 with dropout 0.5, against the mean's 4 and 5: not the default
  tactile_pooling: mean
  tactile_dropout: 0.0  # on the pooled ViT features, in training only
  # each pad's imprint spread beside its force totals, per task name (variants with touch only).
  # Texture Sort, val seeds 104000-104009, Ours, 1000 steps (docs/status.md, stop 43): 10 of 10
  # with it, against 4 of 10 without; held-out first picks sent to the demonstrated side 0.84 (0.68)
  tactile_imprint: {default: false, texture_sort: true, texture_sort_sensor: true}
  use_state: true
  n_obs_steps: 2
  horizon: 16
  n_action_steps: {default: 8, weight_sort: 4}
  n_points: 128
  feature_dim: 64
  rgb_width: 8
  rgb_crop: 76
  unet_dims: [32, 64, 128]
  unet_kernel_size: 5
  unet_groups: 8
  step_embed_dim: 64
  num_train_timesteps: 100
  num_inference_steps: 10
  beta_schedule: squaredcos_cap_v2
  prediction_type: sample
  clip_sample: true
train:
  seed: 0
  # per task name. Pour: chosen on val (seeds 106000-106009, Ours, 10 trials each; docs/status.md):
  # 1000 steps 0 of 10 (the carry undershot: 0.43 of the held-out demos' travel), 3000 1 of 10,
  # 3000 with mirrored windows 2 of 10, 6000 1 of 10; every Pour variant alike. Sweep, the same
  # way (seeds 102000-102009): 3000 steps 1 of 10, 3000 mirrored 3 of 10 (1000: 0 of 20 before).
  # Scoop keeps 1000 (seeds 105000-105009): 3000 steps 1 of 10, 3000 mirrored 0 of 10, 1000 1 of
  # 10 (stop 33); the longer trainings push the ball off the plate (6 and 9 of 10)
  steps: {default: 1000, pour: 3000, sweep: 3000}
  batch_size: 64
  lr: 0.001
  alpha_lr_scale: 10.0
  weight_decay: 1.0e-06
  warmup_steps: 100
  ema_power: 0.75
  ema_max_decay: 0.9999
  checkpoint_every: 250
  # Stack: mirrored windows for every variant alike (clouds, images with the cameras swapped, pads
  # swapped; ocra_train/augment.py; 10 of its 12 demos carry the cup leftwards).
  # Not Weight Sort: its trays sit on fixed sides. Pour: its spout points either way along x, the
  # cup ahead of it (12 of its 19 training demos pour to +x). Sweep: its push direction is drawn
  # all round, its layout x-symmetric
  mirror_x: {default: 0.0, stack: 0.5, stack_single_view: 0.5, stack_converging: 0.5, stack_randomised: 0.5, pour: 0.5,
    sweep: 0.5}
  # keyframe-focused sampling (ocra_train/keyframes.py): the train windows above this quantile of
  # surprise (the chunk's translation against the observed velocity carried on) are drawn
  # 1 + keyframe_repeat times an epoch. Texture Sort, with the imprint, val seeds 104000-104019:
  # 20 of 20; held-out first picks to the demonstrated side 0.92 against 0.84 without (stop 43)
  keyframe_repeat: {default: 0, texture_sort: 3, texture_sort_sensor: 3}
  keyframe_quantile: 0.75
  log_every: 25
  val_every: 250
  eval_stride: 2
  threads: 0
  workers: null
  nproc: 1  # DDP processes per variant (torchrun, gloo; docs/scale.md); the total batch stays batch_size
  variants:
    default: [ours]
    stack: [ours, dp_rgb, dp_wo_oc]
    weight_sort: [ours, ours_wo_tactile, ours_wo_pretrain, ours_wo_fusion]
    sweep: [ours, dp_rgb, dp_wo_oc]
    scoop: [ours, dp_rgb, dp_wo_oc]
    pour: [ours, dp_rgb, dp_wo_oc]
    fragile_cup: [ours, ours_wo_tactile]
    stack_single_view: [ours]
    texture_sort: [ours, ours_wo_tactile, ours_wo_pretrain, ours_wo_fusion]
    texture_sort_sensor: [ours]
    # the rig twins: Ours alone (the image variants can't mirror a converging or randomised rig)
    stack_converging: [ours]
    stack_randomised: [ours]
export: {use_ema: true}
# the LeRobot v3.0 export of each task's dataset (docs/lerobot.md)
export_lerobot: {robot_type: ocra_object_centric, scene_cloud: false}
deploy:
  rate_hz: 10.0
  horizon: {execute_steps: null, playback_speed: 0.5, replan_lead_steps: 2, max_lead_fraction: 0.25, prediction_nice: 19,
    prediction_worker: process, first_chunk_lead_steps: 0}
  grip_pid: {kp: 0.2, ki: 2.0, kd: 0.0, feedforward: 0.6, reference_tau_s: 0.3, derivative_cutoff_hz: 2.0,
    anti_windup: back_calculation, tracking_gain: 5.0}
  force: {min_n: 1.0, max_n: 20.0, ceiling_n: 30.0}
  slip: {enabled: true, friction_coefficient: 0.6, ratio_threshold: 0.8, boost_n: 2.0, decay_n_per_s: 2.0}
  release: {below_n: 0.8, confirm_steps: 3, unloaded_fraction: 0.3, pushed_factor: 2.0, support_min_n: 0.3,
    still_m_s: 0.015, still_steps: 5}   # still_*: the hold rule's end, a plan come to rest (deploy/config.py)
  safety:
    workspace_min: [-0.5, -0.5, 0.005]
    workspace_max: [0.5, 0.5, 0.6]
    workspace_mode: clamp
    max_step_translation_m: 0.03
    max_step_rotation_deg: 15.0
    gross_step_factor: 3.0
    object_lost_frames: 5
    stale_observation_s: 0.25
    held_floor_margin_m: 0.0   # a held object never below where it stood at the grasp (deploy/config.py)
  hardware:
    robot: sim
    gripper: sim
    camera: sim
    tactile: sim
    fairino: {ip: 192.168.58.2, tool: 0, user: 0, velocity_percent: 20.0, blocking: false}
    jodell: {transport: serial, port: /dev/ttyUSB0, baudrate: 115200, slave_id: 9, host: 127.0.0.1, tcp_port: 502,
      timeout_s: 0.5, rated_force_n: 100.0, stroke_m: 0.05, speed: 255}
    realsense:
      serials: {}
      width: 640
      height: 480
      fps: 30
evaluate:
  # the protocol (docs/evaluate.md): val is for choosing params (every default so far was chosen
  # on its seeds 100000-100009); test is for the reported tables only
  trials: 20
  split: test
  seed_offset: {val: 100000, test: 200000}
  variants: [ours]
  camera_override: null
  max_trial_s: 30.0    # per pick: a two-pick trial (texture_sort) gets twice
  video: true
  workers: null


# The paper's analyses beyond the task tables: `make paper` runs paper/dvc.yaml (docs/paper.md).
paper:
  # Stack with cam1 replaced at test time by a view the demonstrations never had; chosen on
  # geometry over the val seeds (tools/view_check.py): the cup starts partly outside it in 2 of 20
  view_generalisation:
    task: stack
    # ours@sensor: the same policy, perceiving online with the depth sensor's frames (any view);
    # ours@fused: the sensor's frames with stereo in their holes (depth.backend fused)
    variants: [ours, ours@sensor, ours@fused]
    camera_override: {camera: cam1, pos: [0.40, -0.32, 0.30], lookat: [0.10, 0.02, 0.02], fovy_deg: 40}
