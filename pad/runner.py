"""Run independent trials of a paper-table protocol, locally in processes or on a Ray cluster.

Results come back in trial order, so a seed gives the same table whatever the number of workers.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Iterator, Sequence
from typing import Any

from domains.errors import BackendMissing, InputError
from domains.reproduce import Table
from domains.workers import worker_pool  # re-exported: the pool lives below every package

#: Table name -> "module:attribute" of its protocol (imported only when asked for).
TABLES: dict[str, str] = {
    "table1": "perception.reproduce:TABLE1",
    "table2": "learning.reproduce:TABLE2",
    "table3": "learning.reproduce:TABLE3",
    "table5": "perception.reproduce:TABLE5",
    "table6": "executor.reproduce:TABLE6",
    "two-arms": "executor.reproduce_arms:TWO_ARMS",
    "faults": "executor.reproduce_faults:FAULTS",
    "table6-replan": "executor.reproduce_faults:TABLE6_REPLAN",
    "states": "perception.reproduce:STATES",
}


def load_table(name: str) -> Table:
    """The protocol of table ``name``; an InputError lists the known names."""
    try:
        target = TABLES[name]
    except KeyError:
        raise InputError(f"unknown table {name!r}; known: {', '.join([*TABLES, 'all'])}") from None
    module_name, attr = target.split(":")
    try:
        module = importlib.import_module(module_name)
        table: Table = getattr(module, attr)
    except (ImportError, AttributeError) as err:
        raise BackendMissing(f"{name}: protocol {target} is not available ({err})") from err
    return table


def run_trials(
    run: Callable[[Any], Any],
    specs: Sequence[Any],
    *,
    workers: int = 1,
    ray_address: str | None = None,
    order: Sequence[int] | None = None,
) -> Iterator[tuple[int, Any]]:
    """Yield ``(index, result)`` as trials finish; callers order by index.

    order: which trial indices to run, in which order (default: all, in index order);
    ``index`` is always the position in ``specs``.
    """
    todo = list(range(len(specs))) if order is None else list(order)
    if ray_address is not None:
        for k, result in _run_ray(run, [specs[i] for i in todo], ray_address):
            yield todo[k], result
        return
    if workers <= 1 or len(todo) <= 1:
        for i in todo:
            yield i, run(specs[i])
        return
    with worker_pool(workers) as pool:
        futures = {pool.submit(run, specs[i]): i for i in todo}
        from concurrent.futures import as_completed

        for fut in as_completed(futures):
            yield futures[fut], fut.result()


def interleaved(n: int) -> list[int]:
    """0..n-1 in an order whose every prefix spreads evenly over the whole range.

    Protocols list their trials grouped (100 per object); run in this order, a run stopped
    part way has sampled every group about equally instead of finishing the first few. The
    k-th trial is the one not yet taken nearest to frac(k * golden ratio) of the range.
    """
    import bisect

    free = list(range(n))
    out = []
    for k in range(n):
        want = ((k * 0.6180339887498949) % 1.0) * n
        j = bisect.bisect_left(free, want)
        if j == len(free) or (j > 0 and want - free[j - 1] <= free[j] - want):
            j -= 1
        out.append(free.pop(j))
    return out


def _run_ray(run: Callable[[Any], Any], specs: Sequence[Any], address: str) -> Iterator[tuple[int, Any]]:
    try:
        import ray
    except ImportError as err:
        raise BackendMissing("--ray needs the ray extra: pip install 'pad-assembly[ray]'") from err
    if not ray.is_initialized():
        ray.init(address=None if address == "local" else address, ignore_reinit_error=True, log_to_driver=False)
    # One remote wrapper, the trial function passed as an argument: ray.remote() refuses
    # builtins and callables that are not plain functions (bound methods, partials).
    remote = ray.remote(_call)
    run_ref = ray.put(run)
    refs = [remote.remote(run_ref, spec) for spec in specs]
    index = {ref: i for i, ref in enumerate(refs)}
    pending = list(refs)
    while pending:
        done, pending = ray.wait(pending, num_returns=1)
        for ref in done:
            yield index[ref], ray.get(ref)


def _call(run: Callable[[Any], Any], spec: Any) -> Any:
    """Run one trial on a Ray worker."""
    return run(spec)
