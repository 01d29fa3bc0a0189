"""Kernel tests: every Numba kernel of ``resnet_mc.kernels`` against ``naive.py``."""
