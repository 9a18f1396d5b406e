"""Speed and memory benchmarks, each against its peer where there is one (``trackstamp bench``).

A benchmark is a function ``fn(quick: bool) -> list[BenchResult]`` registered with
``@register("name")`` in any module of this package; ``discover`` imports them all.
"""

from trackstamp.bench.core import BenchResult, discover, register, run_all, timed

__all__ = ["BenchResult", "discover", "register", "run_all", "timed"]
