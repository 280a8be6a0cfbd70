"""Benchmarks that measure the runtime from outside: speed per stage, memory over a long
episode, localization on a fixed route."""
