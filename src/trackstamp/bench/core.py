"""The benchmark registry, the result record and a small timer."""

from __future__ import annotations

import importlib
import pkgutil
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass

BenchFn = Callable[[bool], list["BenchResult"]]
_REGISTRY: dict[str, BenchFn] = {}


@dataclass(frozen=True)
class BenchResult:
    """One measured figure. ``ratio`` = ours / peer_value (None without a peer); ``meets`` says
    whether ``ours`` reaches ``target`` (higher is better unless ``lower_is_better``)."""

    name: str
    metric: str
    unit: str
    ours: float
    peer: str | None = None
    peer_value: float | None = None
    target: float | None = None
    lower_is_better: bool = False

    @property
    def ratio(self) -> float | None:
        if self.peer_value is None or self.peer_value == 0:
            return None
        return float(self.ours) / float(self.peer_value)

    @property
    def meets(self) -> bool | None:
        if self.target is None:
            return None
        return bool(self.ours <= self.target) if self.lower_is_better else bool(self.ours >= self.target)

    def to_json(self) -> dict:
        d = asdict(self)
        d.pop("lower_is_better")
        d["ratio"] = self.ratio
        d["meets"] = self.meets
        return {k: d[k] for k in ("name", "metric", "unit", "ours", "peer", "peer_value", "ratio", "target", "meets")}


def register(name: str) -> Callable[[BenchFn], BenchFn]:
    def deco(fn: BenchFn) -> BenchFn:
        _REGISTRY[name] = fn
        return fn

    return deco


def discover() -> dict[str, BenchFn]:
    """Import every module of ``trackstamp.bench`` so their ``@register`` calls run."""
    import trackstamp.bench as pkg

    for mod in pkgutil.iter_modules(pkg.__path__):
        if mod.name != "core":
            importlib.import_module(f"trackstamp.bench.{mod.name}")
    return dict(sorted(_REGISTRY.items()))


def run_all(quick: bool, only: list[str] | None = None,
            progress: Callable[[str], None] | None = None) -> list[BenchResult]:
    results: list[BenchResult] = []
    for name, fn in discover().items():
        if only and not any(o in name for o in only):
            continue
        if progress:
            progress(name)
        results.extend(fn(quick))
    return results


def timed(fn: Callable[[], object], repeat: int = 3) -> tuple[float, object]:
    """Best wall time in seconds over ``repeat`` calls, and the last result."""
    best = float("inf")
    out = None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out
