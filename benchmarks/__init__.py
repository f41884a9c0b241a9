"""duavnet benchmarks (issue 9). Run ``python -m benchmarks.run``."""
