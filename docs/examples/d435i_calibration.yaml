# Calibration of the RealSense D435i pair in ../shared/data/real/d435i_pair (1280x720, rectified
# IR), for the RealSense layout of docs/sequence_format.md.
#
# ESTIMATES, not a factory calibration: no calibration file came with the capture. The baseline is
# the D435i's nominal 50 mm; fx = fy = 642.5 px is what makes the camera's own depth agree with our
# disparities at that baseline (the data's README); the principal point is put at the image centre
# ((1280 - 1) / 2, (720 - 1) / 2 with pixel centres at integer coordinates). A real recording should
# take these numbers from the device (rs-enumerate-devices -c, or the SDK's intrinsics of the
# rectified infrared streams).
ir: {width: 1280, height: 720, fx: 642.5, fy: 642.5, cx: 639.5, cy: 359.5}
baseline: 0.05     # metres, IR-left to IR-right
depth_scale: 1000  # camera_depth_mm.png: millimetres
fps: 30
