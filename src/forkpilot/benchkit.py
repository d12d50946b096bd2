"""``forkpilot bench``: every stage measured against a baseline in the same run.

A room exposes ``forkpilot.<room>.bench.run(quick: bool) -> list[BenchRow]``. Each row times our
implementation and, where one exists, a baseline on the same inputs in the same process, so the
ratio is meaningful on whatever machine runs it. Tests never assert a time; this command does the
measuring.
"""

from __future__ import annotations

import importlib
import json
import statistics
import time
from dataclasses import asdict, dataclass, field
from typing import Callable

import typer

#: stage name on the command line -> module that provides ``run(quick)``
STAGES: dict[str, str] = {
    "vehicle": "forkpilot.vehicle.bench",
    "bus": "forkpilot.bus.bench",
    "vision": "forkpilot.vision.bench",
    "sonar": "forkpilot.sonar.bench",
    "ir": "forkpilot.infrared.bench",
    "sim": "forkpilot.sim.bench",
    "run": "forkpilot.guidance.bench",
    "launch": "forkpilot.deploy.bench",
}


@dataclass
class BenchRow:
    """One measured case. Times are seconds per call (medians over repeats)."""

    stage: str
    case: str
    median_s: float
    baseline: str | None = None
    baseline_median_s: float | None = None
    p99_s: float | None = None
    goal: str | None = None
    goal_met: bool | None = None
    extra: dict = field(default_factory=dict)

    @property
    def speedup(self) -> float | None:
        """Baseline time over ours: > 1 means we are faster."""
        if self.baseline_median_s is None or self.median_s <= 0:
            return None
        return self.baseline_median_s / self.median_s


def time_call(fn: Callable[[], object], repeat: int = 15, min_batch_s: float = 2e-3) -> list[float]:
    """Per-call times [s] of ``fn``: ``repeat`` batches, each batch long enough (``min_batch_s``)
    for the clock's resolution not to matter. Returns the per-call time of every batch."""
    fn()  # warm-up: imports, caches, allocations
    number = 1
    while True:
        t0 = time.perf_counter()
        for _ in range(number):
            fn()
        dt = time.perf_counter() - t0
        if dt >= min_batch_s or number >= 1 << 20:
            break
        number *= 2
    samples = [dt / number]
    for _ in range(repeat - 1):
        t0 = time.perf_counter()
        for _ in range(number):
            fn()
        samples.append((time.perf_counter() - t0) / number)
    return samples


def median(samples: list[float]) -> float:
    return float(statistics.median(samples))


def percentile(samples: list[float], q: float) -> float:
    s = sorted(samples)
    if not s:
        return float("nan")
    k = min(len(s) - 1, max(0, int(round(q / 100.0 * (len(s) - 1)))))
    return float(s[k])


def _fmt_time(s: float | None) -> str:
    if s is None:
        return "-"
    if s < 1e-6:
        return f"{s * 1e9:.0f} ns"
    if s < 1e-3:
        return f"{s * 1e6:.2f} µs"
    if s < 1:
        return f"{s * 1e3:.3f} ms"
    return f"{s:.3f} s"


def run_stages(stages: list[str], quick: bool) -> list[BenchRow]:
    rows: list[BenchRow] = []
    for stage in stages:
        module_name = STAGES[stage]
        try:
            module = importlib.import_module(module_name)
        except ModuleNotFoundError as exc:
            if exc.name and module_name.startswith(exc.name):
                continue
            raise
        rows.extend(module.run(quick=quick))
    return rows


def register(root: typer.Typer) -> None:
    @root.command("bench")
    def bench(
        stages: list[str] = typer.Argument(None, help=f"Stages to measure (default all): {', '.join(STAGES)}."),
        quick: bool = typer.Option(False, "--quick", help="Fewer repeats (a smoke run)."),
        as_json: bool = typer.Option(False, "--json", help="Print one JSON object per row."),
    ) -> None:
        """Time each stage against a baseline in the same run; print medians and ratios."""
        from rich.console import Console
        from rich.table import Table

        from forkpilot.errors import ForkpilotError

        chosen = list(stages) if stages else list(STAGES)
        unknown = [s for s in chosen if s not in STAGES]
        if unknown:
            raise ForkpilotError(f"unknown bench stage {unknown[0]!r}; choose from {', '.join(STAGES)}")
        rows = run_stages(chosen, quick)
        if as_json:
            for r in rows:
                d = asdict(r)
                d["speedup"] = r.speedup
                typer.echo(json.dumps(d))
            return
        table = Table(title="forkpilot bench (median per call; speedup = baseline / ours)")
        for col in ("stage", "case", "ours", "p99", "baseline", "baseline time", "speedup", "goal", "met"):
            table.add_column(col)
        for r in rows:
            table.add_row(
                r.stage,
                r.case,
                _fmt_time(r.median_s),
                _fmt_time(r.p99_s),
                r.baseline or "-",
                _fmt_time(r.baseline_median_s),
                f"{r.speedup:.2f}x" if r.speedup is not None else "-",
                r.goal or "-",
                {True: "yes", False: "NO", None: "-"}[r.goal_met],
            )
        console = Console()
        if not console.is_terminal:
            console = Console(width=200)
        console.print(table)
