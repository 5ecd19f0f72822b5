"""wheelintent: drive a powered wheelchair with small head or hand motions seen by a camera.

Subpackages (one per top-level folder of the repository):

- ``wheelintent.core``: frame-level maths shared by training and the runtime
- ``wheelintent.dataset``: the labelled-data format (docs/DATASET.md): loader and checker
- ``wheelintent.synth``: synthetic labelled scenes
- ``wheelintent.training``: builds and evaluates recognisers
- ``wheelintent.export``: ONNX graphs plus one bundle.json
- ``wheelintent.runtime``: the edge runtime
- ``wheelintent.firmware_link``: the serial protocol to the motor microcontroller
- ``wheelintent.models``: the default bundles
"""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("wheelintent")
except PackageNotFoundError:  # pragma: no cover - running from a bare checkout
    __version__ = "0.0.0+unknown"
