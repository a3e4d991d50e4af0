"""Studies built on the benchmark: robustness sweeps, expert datasets and demonstrations."""
