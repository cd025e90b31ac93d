# nslslam structured-light sequence; see docs/sequence_format.md
format: nslslam-sl
version: 1
mode: stereo
num_frames: 1
fps: 30
depth_scale: 5000
rgb: {width: 4, height: 3, fx: 50, fy: 50, cx: 1.5, cy: 1}
ir_left: {width: 4, height: 3, fx: 50, fy: 50, cx: 1.5, cy: 1}
ir_right: {width: 4, height: 3, fx: 50, fy: 50, cx: 1.5, cy: 1}
ir_left_from_ir_right: [1, 0, 0, 0.050000000000000003, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1]
rgb_from_ir_left: [1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1]
baseline: 0.050000000000000003
