"""Benchmark scripts (run through scripts/bench*); each writes its own section of BENCHMARKS.md."""
