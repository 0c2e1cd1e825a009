"""Benchmarks that print their figures (``gcs bench core|loop|bus``).

Targets are met here, not in timed tests: the machines are shared and noisy, so every
figure is a median or percentile over many samples, and alternatives run side by side.
"""
