# Parameters of the dataset_player node (launch/play_dataset.launch).
format: auto                 # auto | rgbd | dtu-test | blendedmvs | middlebury | colmap | dtu-train
rate: 5.0                    # frames per second
loop: false                  # start over at the end
publish_depth: true          # ground-truth depth on ~depth when the dataset has it (REP 118)
world_frame: world           # tf parent (REP 105 fixed frame)
camera_frame: camera_optical # tf child and header.frame_id of the images (optical frame)
frame_stride: 1              # RGB-D sequences: play every k-th frame
max_frames: 0                # 0 = all
color_intrinsics: []         # RGB-D: colour fx fy cx cy when they differ (7-Scenes: [525, 525, 320, 240])
