"""Fast tests that kill mutants benchmarks/mutation.py found alive in the io modules (independent values)."""
