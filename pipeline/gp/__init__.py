"""Gaussian-process dynamics: GPyTorch fit, closed-form posterior, affine linearisation."""
