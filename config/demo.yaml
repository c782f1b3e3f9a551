# Overrides of config/default.yaml for the demo (launch/demo.launch, scripts/demo.sh): the
# node's network input (320x256, the pixel scale the default weights were trained at), one
# thread each for inference and adaptation so that both workers run side by side on a 2-core
# machine, depth published at the network input size, the map and weights written by the demo
# recorder (not on shutdown).
max_input_width: 320
max_input_height: 256
inference_threads: 1
adaptation_threads: 1
depth_upsample_factor: 4
depth_upsample: bilinear
adaptation_steps_per_keyframe: 4
status_publish_rate: 4.0
map_publish_rate: 1.0
save_on_shutdown: false
