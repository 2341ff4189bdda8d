"""Gateware: Amaranth 0.5 streaming kernels, one per file, each the twin of a golden operator."""
