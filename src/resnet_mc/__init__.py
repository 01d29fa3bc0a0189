"""resnet-mc: Monte Carlo reproduction of Lyapunov-based ResNet adaptive control."""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("resnet-mc")
except PackageNotFoundError:  # running from a source tree without install
    __version__ = "0.0.0+unknown"

