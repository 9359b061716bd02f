"""Robustness studies: a sweep's spec, its runner, its report, margin searches and their statistics."""
