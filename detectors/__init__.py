"""Pluggable 2D keypoint stage: bundled BlazePose ONNX, user ONNX models, annotation readers."""
