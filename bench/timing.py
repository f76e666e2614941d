"""Shared timing helper for the bench/ scripts: median and minimum of repeated runs, after one warm-up."""
import statistics
import time


def median_us(fn, runs):
    fn()
    samples = []
    for _ in range(runs):
        t = time.perf_counter()
        fn()
        samples.append((time.perf_counter() - t) * 1e6)
    return statistics.median(samples), min(samples)
