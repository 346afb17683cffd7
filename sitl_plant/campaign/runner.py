"""Running a campaign's harness runs on a backend, one row per run.

Backends: ``local``, a process pool on this machine (``workers`` processes, default the CPU
count; one worker runs in this process), and ``ray``, tasks on a Ray cluster (``ray_address``,
or a local Ray instance started for the campaign and stopped after it; ``workers`` then
caps the CPUs of that local instance, a cluster uses the CPUs it has).

Runs go to the workers in batches, each batch a list of run specs (a few small mappings):
about BATCHES_PER_WORKER batches per worker, so a task's scheduling (a process round trip
locally, a few milliseconds on Ray) is paid once per several runs of seconds each, while
runs of unequal length still even out across workers. A worker builds each run's scenario,
flies it with :func:`sitl_plant.harness.runner.run` and returns its row. A run that raises
is a row with ``status: error`` and the message: it never ends the campaign. Rows come back
in index order, so the table does not depend on the backend or the number of workers (each
run draws from its own generator, :mod:`sitl_plant.campaign.spec`); only ``wall_time_s``
differs.

Columns: ``run``, ``seed``, ``vary.<key>`` for each varied key, ``status``, ``error``,
``sim_time_s``, ``wall_time_s``, the run's tracking figures (``rmse_m``, ...), the
estimates (``est_mass_kg``, ``est_jxx_kg_m2`` ...), the truth, ``mass_error_rel`` and
``inertia_error_max_rel`` (the largest of the three axes, by magnitude).
"""

from __future__ import annotations

import csv
import math
import multiprocessing
import os
import socket
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path
from typing import Callable

from companion.config import ConfigError
from sitl_plant.campaign.spec import CampaignSpec, RunSpec, sample, validated

BATCHES_PER_WORKER = 16  # runs of unequal length even out across workers; still few round trips
AXES = ("xx", "yy", "zz")


def run_row(run: RunSpec, base_dir: str | None) -> dict:
    """Fly one run; its row (an exception becomes ``status: error``)."""
    from sitl_plant.harness.runner import run as fly
    from sitl_plant.harness.scenario import scenario_from_mapping

    row: dict = {"run": run.index, "seed": run.seed,
                 **{f"vary.{k}": v for k, v in run.values.items()}}
    try:
        scenario = scenario_from_mapping(run.scenario, f"run {run.index}",
                                         None if base_dir is None else Path(base_dir))
        result = fly(scenario)
    except Exception as exc:  # noqa: BLE001 - a run's failure is a row, not the end
        row.update(status="error", error=f"{type(exc).__name__}: {exc}".splitlines()[0])
        return row
    row.update(status=result.status, error="", sim_time_s=result.sim_time_s,
               wall_time_s=result.wall_time_s, **result.tracking)
    row["truth_mass_kg"] = result.truth_mass_kg
    for axis, value in zip(AXES, result.truth_inertia_kg_m2):
        row[f"truth_j{axis}_kg_m2"] = value
    est = result.estimates or {}
    mass, inertia = est.get("mass"), est.get("inertia")
    row["est_mass_kg"] = mass
    row["mass_error_rel"] = (None if mass is None else mass / result.truth_mass_kg - 1.0)
    errors = []
    for i, axis in enumerate(AXES):
        value = None if inertia is None else inertia[i]
        row[f"est_j{axis}_kg_m2"] = value
        if value is not None:
            errors.append(value / result.truth_inertia_kg_m2[i] - 1.0)
    row["inertia_error_max_rel"] = max(errors, key=abs) if errors else None
    return row


def _run_batch(batch: list[RunSpec], base_dir: str | None) -> list[dict]:
    return [run_row(run, base_dir) for run in batch]


_CHILD: ProcessPoolExecutor | None = None  # a Ray worker's own interpreter for its batches


def _run_batch_in_child(batch: list[RunSpec], base_dir: str | None) -> list[dict]:
    """:func:`_run_batch` in a child interpreter this process keeps (started on its first
    batch, with the numba cache loaded once). Inside a Ray worker the harness ran 20 %
    slower than in a process of its own (73x against 92x real time, the same runs, the
    same machine): Ray's runtime in the process costs the interpreter that much, and a
    child started from the worker runs at full speed."""
    global _CHILD
    if _CHILD is None:
        _CHILD = ProcessPoolExecutor(max_workers=1, mp_context=multiprocessing.get_context("spawn"))
    return _CHILD.submit(_run_batch, batch, base_dir).result()


def batches(runs: list[RunSpec], workers: int) -> list[list[RunSpec]]:
    """Contiguous batches, about BATCHES_PER_WORKER per worker."""
    size = max(1, math.ceil(len(runs) / (workers * BATCHES_PER_WORKER)))
    return [runs[i:i + size] for i in range(0, len(runs), size)]


BACKENDS = ("local", "ray")
Progress = Callable[[int, int], None]


def run_campaign(spec: CampaignSpec, workers: int | None = None, done: set[int] = frozenset(),
                 progress: Progress | None = None, backend: str = "local",
                 ray_address: str | None = None) -> list[dict]:
    """The rows of every run not in ``done`` (their indices), in index order;
    ``progress(finished, total)`` after each batch. Every scenario is validated first."""
    if backend not in BACKENDS:
        raise ConfigError(f"backend: expected one of {', '.join(BACKENDS)}, got {backend!r}")
    if workers is not None and workers < 1:
        raise ConfigError(f"workers: expected 1 or more, got {workers}")
    runs = sample(spec)
    validated(spec, runs)  # a bad value stops the campaign before anything runs
    todo = [r for r in runs if r.index not in done]
    base = None if spec.base_dir is None else str(spec.base_dir)
    rows: list[dict] = []

    def finished(batch_rows: list[dict]) -> None:
        rows.extend(batch_rows)
        if progress is not None:
            progress(len(rows), len(todo))

    if backend == "ray":
        _run_on_ray(todo, base, workers, ray_address, finished)
    elif (workers or os.cpu_count() or 1) == 1:
        for batch in batches(todo, 1):
            finished(_run_batch(batch, base))
    else:
        workers = workers or os.cpu_count() or 1
        with ProcessPoolExecutor(max_workers=workers) as pool:
            futures = [pool.submit(_run_batch, batch, base) for batch in batches(todo, workers)]
            for future in as_completed(futures):
                finished(future.result())
    return sorted(rows, key=lambda r: r["run"])


def _ray():
    try:
        import ray
    except ImportError:
        raise ConfigError("backend ray: needs ray (pip install '.[ray]')") from None
    return ray


RAY_CONNECT_TIMEOUT_S = 5.0


def _probe(address: str) -> None:
    """Fail in seconds, naming the address, where nothing listens (Ray itself retries for
    minutes). ``auto`` (the cluster this machine belongs to) is left to Ray."""
    target = address.removeprefix("ray://")
    if target == "auto":
        return
    host, _, port = target.rpartition(":")
    if not host or not port.isdigit():
        raise ConfigError(f"--ray-address {address}: expected HOST:PORT, ray://HOST:PORT or auto")
    try:
        socket.create_connection((host, int(port)), RAY_CONNECT_TIMEOUT_S).close()
    except OSError as exc:
        raise ConfigError(f"--ray-address {address}: no Ray head there ({exc})") from None


def _run_on_ray(todo: list[RunSpec], base: str | None, workers: int | None,
                address: str | None, finished: Callable[[list[dict]], None]) -> None:
    """The batches as Ray tasks (one CPU each), collected as they finish. Connects to
    ``address`` (a cluster: ``ray start --head`` on one machine), or to the instance this
    process already has, or starts a local one and stops it afterwards, whatever happens."""
    ray = _ray()
    started = not ray.is_initialized()
    if started:
        if address:
            _probe(address)
        try:
            # "local": a new instance, never a cluster found on this machine by accident.
            # Ray starts its workers at nice 15, to leave a shared node responsive; the
            # instance started here exists for the campaign alone, and at nice 15 a run
            # took 26 % longer (2 cores, Ray's own processes busy beside it) than at 0.
            local = {} if address else {"num_cpus": workers,
                                        "_system_config": {"worker_niceness": 0}}
            ray.init(address=address or "local", include_dashboard=False,
                     log_to_driver=False, configure_logging=True, logging_level="warning",
                     **local)
        except ConnectionError as exc:
            raise ConfigError(f"--ray-address {address}: {exc}".splitlines()[0]) from None
    try:
        cpus = max(1, int(ray.cluster_resources().get("CPU", 1)))
        task = ray.remote(num_cpus=1, max_retries=0)(_run_batch_in_child)
        pending = [task.remote(batch, base) for batch in batches(todo, cpus)]
        while pending:
            ready, pending = ray.wait(pending, num_returns=1)
            finished(ray.get(ready[0]))
    finally:
        if started:
            ray.shutdown()


FORMATS = (".csv", ".parquet")


def _check_format(path: Path) -> str:
    suffix = path.suffix.lower()
    if suffix not in FORMATS:
        raise ConfigError(f"-o {path}: results go to a .csv or .parquet file")
    return suffix


def _pyarrow(path: Path):
    try:
        import pyarrow
        import pyarrow.parquet
    except ImportError:
        raise ConfigError(f"-o {path}: Parquet needs pyarrow (pip install '.[parquet]'), or "
                          f"write a .csv") from None
    return pyarrow


def read_rows(path: Path) -> list[dict]:
    """The rows of a results table (CSV: numbers as floats, blanks as None)."""
    if _check_format(path) == ".parquet":
        return _pyarrow(path).parquet.read_table(path).to_pylist()

    def value(text: str):
        if text == "":
            return None
        try:
            return float(text)
        except ValueError:
            return text

    with open(path, newline="") as f:
        return [{k: value(v) for k, v in row.items()} for row in csv.DictReader(f)]


def write_rows(path: Path, rows: list[dict]) -> None:
    """All rows, in index order, the union of their columns in first-seen order (missing
    values blank, or null in Parquet); written whole or not at all."""
    suffix = _check_format(path)
    columns: dict[str, None] = {}
    for row in rows:
        columns.update(dict.fromkeys(row))
    ordered = sorted(rows, key=lambda r: r["run"])
    partial = path.with_name(path.name + ".partial")
    if suffix == ".parquet":
        pa = _pyarrow(path)
        table = pa.Table.from_pylist([{k: r.get(k) for k in columns} for r in ordered])
        pa.parquet.write_table(table, partial)
    else:
        with open(partial, "w", newline="") as f:
            writer = csv.DictWriter(f, fieldnames=list(columns), restval="")
            writer.writeheader()
            for row in ordered:
                writer.writerow({k: "" if v is None else v for k, v in row.items()})
    os.replace(partial, path)
