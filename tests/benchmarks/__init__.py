"""Benchmarks (run by ``make bench``, not by ``make test``): each figure beside its baseline."""
