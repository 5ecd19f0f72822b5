"""Turns a trained recogniser into ONNX graphs plus one bundle.json."""
