"""`make bench`: measurements written to BENCHMARKS.md."""
