"""Benchmarks and the paper's experiments: `make bench`, `make paper`. They print figures
and write them into docs/; tests live in tests/ and assert behaviour, not timings."""
