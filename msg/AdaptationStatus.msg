# State of the online self-supervised adaptation of the mapping node.
std_msgs/Header header
string state                  # "running", "paused", "diverged-rolled-back", ...
uint32 steps                  # self-supervised steps taken since start or reset
uint32 accepted_updates       # adapted weights that passed the ground-truth-free check
uint32 rejected_updates       # adapted weights that did not and were discarded
uint32 rollbacks              # divergences rolled back to the last good weights
float32 loss                  # L_self of the last step
float32 loss_running          # running mean of L_self
float32 holdout_error_serving    # photometric + SSIM error of the serving weights (held-out windows)
float32 holdout_error_candidate  # the same for the candidate weights
