# State of the mapping node: the online self-supervised adaptation and the pipeline's counters.
# Published on ~adaptation once per inferred keyframe and at ~status_publish_rate.
std_msgs/Header header
string state                  # idle | running | paused | rolled-back | disabled
bool enabled                  # adaptation switched on (~set_adaptation, ~adaptation_enabled)
uint32 steps                  # self-supervised steps taken since start or reset
uint32 accepted_updates       # adapted weights that passed the ground-truth-free check
uint32 rejected_updates       # adapted weights that did not and were discarded
uint32 rejected_inconsistent  # of those: lower held-out error, but not consistently (adaptation_min_gain_t)
uint32 rollbacks              # divergences rolled back to the last good weights
uint32 reverts                # guard checks that went back to the initial weights (they scored better)
uint32 dropped_steps          # granted steps dropped because too many were pending
uint32 pending_steps          # granted steps not taken yet
float32 loss                  # L_self of the last step
float32 loss_running          # running mean of L_self
float32 holdout_error_serving    # photometric + SSIM error of the serving weights (held-out windows)
float32 holdout_error_candidate  # the same for the candidate weights
float32 holdout_gain_t           # the candidate's gain over its standard error across tiles (NaN: not scored)
float32 learning_rate         # of the adaptation steps
uint32 replay_size            # windows in the replay buffer
uint32 holdout_windows        # windows in the held-out set
uint32 weights_version        # of the serving weights: +1 per accepted update, revert or reset
float32 adaptation_ms         # duration of the last step
float32 mean_adaptation_ms    # mean duration of a step
string last_event             # the last rollback / rejection / snapshot error, for people

# Pipeline counters since the node started.
uint32 frames_received        # image + camera_info pairs received
uint32 frames_unsupported     # refused for their encoding (see /diagnostics for which)
uint32 frames_without_pose    # dropped: no pose (tf / pose topic) within ~tf_wait_timeout
uint32 frames_rejected        # refused by the pipeline or the conversion (bad image / camera_info)
uint32 keyframes              # frames selected as keyframes
uint32 keyframes_dropped      # keyframes dropped because inference was busy (drop_oldest)
uint32 pose_jumps             # frames whose pose jumped (pose_jump_max_speed): a new segment
string last_pose_jump         # the last one, for people
uint32 inferences             # keyframes inferred (depth published)
float32 inference_ms          # duration of the last inference
float32 mean_inference_ms     # mean duration of an inference
uint32 map_voxels             # voxels in the global map
