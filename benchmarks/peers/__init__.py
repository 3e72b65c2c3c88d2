"""Independent peer formulations of the rod model, for cross-checks and benchmarks."""
