"""Fast tests that kill mutants benchmarks/mutation.py found alive in the model modules (independent values)."""
