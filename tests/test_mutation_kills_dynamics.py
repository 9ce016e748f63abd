"""Fast tests that kill mutants benchmarks/mutation.py found alive in the dynamics modules (independent values)."""
