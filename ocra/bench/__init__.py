"""The benchmarks, one module per room they measure: the top floor, beside the CLI.

`ocra bench NAME` (ocra/commands/bench.py) runs one of them; each module's `bench_<name>(quick)`
returns a flat dict of figures. They may import any room; no room imports them.
"""
