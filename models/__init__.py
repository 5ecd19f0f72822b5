"""Default bundles shipped with the package (data only: ONNX graphs and JSON)."""
