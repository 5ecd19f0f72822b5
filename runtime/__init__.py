"""The minimal edge runtime: numpy, OpenCV, onnxruntime and pyserial only."""
