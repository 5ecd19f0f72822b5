"""Frame-level maths shared by training and the runtime (numpy and OpenCV only)."""
