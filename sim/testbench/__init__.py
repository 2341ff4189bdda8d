"""cocotb test modules, one per kernel, started by the runner in :mod:`lanner.sim.runner`."""
