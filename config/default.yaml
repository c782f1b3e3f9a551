# Parameters of the mapping node (mapping_node / adaptive_mvs/MappingNodelet), with their
# defaults. The launch files load this file into the node's private namespace, then override
# model_path and the frames from their arguments. `amvs adapt-bag --config` reads the same
# file: it skips the node-only parameters (first block). Reference: docs/ROS_API.md.

# ---- Node only (ROS side) --------------------------------------------------------------------
world_frame: world            # fixed frame of the poses and of ~map (REP 105)
camera_frame: ""              # optical frame of the camera; "" = the image header's frame_id
pose_source: tf               # tf | pose (geometry_msgs/PoseStamped) | odometry (nav_msgs/Odometry)
pose_topic: pose              # pose_source pose|odometry: topic with T_world_cam of the camera
pose_tolerance: 0.05          # s: nearest pose message must be this close to the image stamp
tf_wait_timeout: 0.5          # s (wall clock) a frame waits for its pose before it is dropped
max_frames_waiting_for_tf: 10 # frames waiting for their pose at most (oldest dropped first)
map_publish_rate: 1.0         # Hz of ~map (latched); 0 = never (~save_map still works)
status_publish_rate: 2.0      # Hz of ~adaptation besides one per keyframe; 0 = per keyframe only
diagnostics_rate: 1.0         # Hz of /diagnostics; 0 = none
map_path: ~/.ros/adaptive_mvs_map.ply         # ~save_map and shutdown write the map here (PLY)
weights_path: ~/.ros/adaptive_mvs_weights.pt  # ~save_weights and shutdown write weights here
save_on_shutdown: true        # on shutdown: the map if it has points, weights if they changed
image_queue_size: 2           # subscriber queue of image + camera_info
image_transport: raw          # raw | compressed | ... (image_transport plugin of ~image)

# ---- Network and inference -----------------------------------------------------------------
model_path: ""                # checkpoint (.pt); launch files: models/adaptive_mvs_default.pt
device: auto                  # auto | cpu | cuda | cuda:N (auto = cuda when available)
inference_threads: 0          # intra-op threads of inference on CPU (0 = all cores)
max_input_width: 320          # network input: scale down (never up) to fit, then crop to x32
max_input_height: 256         # network input height limit (pixels)
num_depths: 0                 # depth hypotheses D, multiple of 8 (0 = the checkpoint's)
depth_sampling: ""            # uniform_depth | inverse_depth ("" = the checkpoint's)
depth_min: 0.0                # nearest hypothesis in metres; set with depth_max: a fixed range
depth_max: 0.0                # farthest hypothesis in metres (both 0: chosen by depth_range)
# Range of each window's D hypotheses (docs/MAPPING_PIPELINE.md): scene = fitted to the depth the
# nearest inferred keyframes predicted (the checkpoint's range until there is such a history, or
# when the view moved away from it); checkpoint = the checkpoint's range for every window (0.3..20
# m for the default weights); fixed = depth_min..depth_max.
depth_range: scene
depth_range_percentile_low: 0.02     # scene: quantiles of the history's confident depth ...
depth_range_percentile_high: 0.98
depth_range_margin: 1.0              # ... widened to [low / 2, high * 2]
depth_range_min_ratio: 2.0           # depth_max / depth_min at least (room to recover)
depth_range_min_confidence: 0.3      # history pixels below this confidence are not used
depth_range_history: 4               # inferred keyframes read: the window's neighbours first
depth_range_max_distance: 1.0        # ... all within this distance of the reference (m)
depth_range_min_coverage: 0.5        # they must cover this part of the view, else the checkpoint's
depth_range_saturated_fraction: 0.05 # more history at an end of its planes: that end opens
depth_range_planes: auto             # auto: all for weights trained per sample, else spacing |
                                     # spacing: the checkpoint's plane spacing, as many planes as
                                     # the range needs (fewer, faster) | all: all D planes over it
depth_range_min_planes: 16           # spacing: at least this many planes (multiple of 8)
inference_queue_size: 2       # keyframes waiting for inference
queue_policy: drop_oldest     # drop_oldest (live: never blocks the callback) | block (offline)
integrate_map: true           # fuse the inferred keyframes into the global map
fast_inference: true          # BatchNorm folded into the convolutions (false: reference path)

# ---- Keyframes and windows -----------------------------------------------------------------
keyframe_min_translation: 0.05  # new keyframe after this much camera motion (m)
keyframe_min_rotation_deg: 5.0  # ... or this much rotation (degrees)
keyframe_min_interval: 0.0      # at least this many seconds between keyframes
pose_jump_max_speed: 10.0       # a pose moving faster between frames is a jump (relocalisation,
                                # odometry reset): a new segment, never paired with the old (m/s; 0 = off)
pose_jump_max_angular_speed: 720.0  # ... or turning faster (deg/s; 0 = off)
map_reset_on_jump: false        # clear the map at a pose jump instead of keeping it
inference_neighbours: 4         # N neighbours of an inference window (paper: 4)
adaptation_neighbours: 2        # N neighbours of an adaptation window (paper: 2)
min_baseline: 0.03              # neighbours closer than this are skipped (m, no parallax)
max_baseline: 1.0               # neighbours further than this are skipped (m, little overlap)
scene_depth: 2.0                # depth for the overlap score before any prediction (m)
max_keyframes: 32               # keyframes kept as neighbour candidates
min_parallax_deg: 1.0           # windows triangulating the scene under this angle publish no depth

# ---- Online adaptation (self-supervised, tau frozen) -----------------------------------------
adaptation_enabled: true               # adapt the network online (~set_adaptation switches it)
adaptation_optimizer: adam             # adam | sgd | meta_sgd (SGD at the weights' learned
                                       # inner rates: amvs train --meta-learn-rates true)
adaptation_lr: 1.0e-5                  # learning rate of the self-supervised steps (adam, sgd)
adaptation_rate_scale: 1.0             # meta_sgd: factor on every learned inner rate
adaptation_grad_clip: 1.0              # max gradient norm (<= 0: off)
adaptation_parts: all                  # all | comma-separated: feature, cost_regularization, refine
adaptation_freeze_bn: true             # BatchNorm keeps its running statistics
adaptation_budget: keyframes           # keyframes: steps_per_keyframe per keyframe |
                                       # continuous: whenever the adaptation worker is free
adaptation_max_steps_per_second: 0.0   # continuous: steps per second at most (0 = no limit)
adaptation_steps_per_keyframe: 4       # steps granted per keyframe
adaptation_max_pending_steps: 4        # granted steps waiting at most (more are dropped)
adaptation_replay_size: 16             # windows in the replay buffer
adaptation_step_windows: 2             # windows per step: 1 = one replayed, B = newest + B-1 replayed
adaptation_min_parallax_deg: 3.0       # windows under this parallax are not adapted on (0 = off)
adaptation_loss_views: 2               # later keyframes warped for a window's loss (0 = its own sources)
adaptation_max_input_width: 160        # adaptation windows scaled down to fit (0 = inference's)
adaptation_max_input_height: 128
adaptation_guard: true                 # accept adapted weights only if held-out error improves
adaptation_holdout_every: 4            # every n-th window is held out (never trained on)
adaptation_holdout_size: 4             # held-out windows kept
adaptation_validate_every: 8           # steps between guard checks
adaptation_min_improvement: 0.0        # relative held-out gain needed to accept
adaptation_min_gain_t: 1.0             # held-out gain over its standard error across tiles (0 = off)
adaptation_reset_after_rejections: 3   # restart the candidate after this many rejections
adaptation_revert_to_initial: true     # back to the initial weights when they beat the adapted ones
adaptation_max_moved_fraction: 0.0     # candidate moves more confident held-out depth than this share:
                                       # it needs a gain t of moved_gain_t (0 = off)
adaptation_move_threshold: 0.05        # ... a pixel has moved when its depth changed by this (relative)
adaptation_move_min_confidence: 0.5    # ... pixels the initial weights are this confident of count
adaptation_moved_gain_t: 3.0           # ... the gain t such a candidate needs
adaptation_map_agreement: false        # reject candidates whose depth agrees less with the map's
                                       # consistent depth on the held-out windows
adaptation_map_agreement_tolerance: 0.0  # ... increase of that mean relative error accepted
adaptation_guard_judge: photometric    # what a candidate must be better at: photometric | map (the
                                       # held-out windows' map targets) | either
adaptation_map_photometric_tolerance: 0.01  # map test: relative rise of the photometric error allowed
adaptation_holdout_old: 0              # held-out places kept for a sample of older windows
adaptation_selftrain_weight: 0.0      # self-training: weight of the L1 term on depth that agrees across
                                       # keyframes of the map (0 = off)
adaptation_self_weight: 1.0            # weight of L_self in a step (0: the targets alone)
adaptation_selftrain_min_views: 2      # other keyframes a target pixel agrees with (3 in all)
adaptation_selftrain_min_confidence: 0.5  # reference confidence a target pixel needs
adaptation_selftrain_max_relative_depth: 0.01  # agreement: relative depth difference
adaptation_selftrain_plane_fill: false  # targets also on the planes that a tile's targets lie on
adaptation_selftrain_plane_max_residual: 0.02  # ... relative depth of every target off its plane
adaptation_oracle: false               # measurements only: steps learn the windows' ground truth
adaptation_rehearsal_every: 0          # every n-th step also learns a rendered window with its exact
                                       # depth, so the prior is not forgotten (0 = off)
adaptation_rehearsal_weight: 1.0       # ... weight of its supervised loss
adaptation_rehearsal_domain: indoor-room  # ... rendered domain (amvs render --list-domains)
adaptation_rehearsal_windows: 6        # ... windows rendered once, at the adaptation windows' size
adaptation_anchor_weight: 0.0          # L2-SP pull of the adapted weights towards the initial ones
adaptation_max_drift: 0.0              # adapted tensors stay within this relative distance of the
                                       # initial ones (0.01 = 1 %; 0 = off)
adaptation_keep_weight: 0.0            # pull of the depth towards the initial weights' depth off the
                                       # map's targets (0 = off)
adaptation_divergence_factor: 5.0      # loss above this x its running mean = divergence
adaptation_divergence_warmup: 5        # steps before the running-mean test
adaptation_loss_running_decay: 0.9     # decay of the loss's running mean
adaptation_snapshot_every_s: 0.0       # seconds between weight snapshots (0 = none)
adaptation_snapshot_path: ""           # where snapshots go (.pt)
adaptation_audit: false                # score guard decisions against ground truth (adapt-bag)
adaptation_threads: 1                  # intra-op threads of adaptation on CPU (0 = all cores)
adaptation_nice: 19                    # adaptation thread nice +19: it runs on what inference leaves idle
adaptation_seed: 1                     # seed of the replay sampling
adaptation_gamma_photo: 5.0            # L_self: photometric weight
adaptation_gamma_ssim: 1.0             # L_self: SSIM weight
adaptation_gamma_smooth: 0.01          # L_self: smoothness weight
adaptation_view_reduction: sum         # L_self: sum over the sources | min per pixel
adaptation_normalize_exposure: false   # L_self: sources scaled to the reference's mean colour
adaptation_gamma_mask: 0.5             # L_self: -log C_tau weight

# ---- Global map ----------------------------------------------------------------------------
map_voxel_size: 0.02            # voxel edge (m)
map_max_voxels: 2000000         # voxels kept at most (least recently seen evicted; 0 = unbounded)
map_max_radius: 0.0             # voxels further from the camera are dropped (m, 0 = off)
map_min_observations: 1         # voxels seen fewer times are left out of ~map
map_min_confidence: 0.8         # pixels with confidence above this go into the map
map_min_consistent_views: 1     # agreeing neighbour depth maps a pixel needs
map_max_reprojection_px: 1.0    # consistency: reprojection error (px)
map_max_relative_depth: 0.01    # consistency: relative depth difference

# ---- Published depth and clouds ------------------------------------------------------------
depth_upsample: bilinear        # bilinear | guided (edge-preserving) when upsampling
depth_upsample_factor: 1        # 1 (network grid: input/4, input/2 with refined weights) | 2 | 4 (network input size)
depth_min_confidence: 0.0       # ~depth is NaN below this confidence
cloud_min_confidence: 0.5       # ~cloud keeps points above this confidence
