"""`headshop batch fit|age|report INPUT -o OUTDIR`: one command over a folder or a CSV manifest, on Dask.

Each item runs the ordinary sub-command (`headshop fit`, `age`, `report`) in a Dask worker process, so a batch
gives exactly what the single commands give. A local cluster is started unless ``--scheduler`` names one. The
summary CSV is rewritten after every item, so an interrupted batch leaves a true record; a re-run skips the items
whose output exists (outputs are written atomically, so an existing one is whole). One failing item never stops
the others.
"""
from __future__ import annotations

import argparse
import contextlib
import csv
import io
import json
import os
import shlex
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

MESH_SUFFIXES = (".obj", ".ply", ".stl", ".off", ".glb", ".gltf", ".vtk", ".vtp")
INPUT_SUFFIXES = {"fit": MESH_SUFFIXES, "age": (".head",), "report": (".hcase", ".head")}
SUMMARY_COLUMNS = ("id", "input", "output", "outcome", "exit_code", "confidence", "seconds", "message")
MANIFEST_INPUT = ("input", "scan", "head", "case")   # the first of these columns a manifest has names the input


@dataclass
class Item:
    """One run of a batch: the input file, where its output goes and the sub-command's arguments."""

    id: str
    input: str
    output: str
    argv: list = field(default_factory=list)


def register(sub) -> None:
    p = sub.add_parser("batch", help="run fit, age or report over a folder or a CSV manifest on Dask",
                       description="Run `headshop fit`, `age` or `report` over every file of a folder or every row "
                       "of a CSV manifest (columns: input or scan/head/case; optional id, output, landmarks, sex, "
                       "age, to; relative paths are relative to the manifest). --options is passed to every run, "
                       "e.g. `headshop batch fit scans/ -o fits/ --options \"--iterations 2 --units mm\"`.")
    p.add_argument("task", choices=sorted(INPUT_SUFFIXES), help="the sub-command to run for each item")
    p.add_argument("input", help="a folder (every file of the task's kinds) or a CSV manifest")
    p.add_argument("-o", "--output", required=True, help="folder for the outputs (made if missing)")
    p.add_argument("--summary", help="the summary CSV (default OUTDIR/summary.csv)")
    p.add_argument("--workers", type=int, default=0, help="local worker processes (default: one per CPU core)")
    p.add_argument("--scheduler", metavar="ADDRESS", help="an existing Dask scheduler, e.g. tcp://10.0.0.5:8786 "
                   "(the workers there need Head Shop installed and the files at the same paths)")
    p.add_argument("--to", type=float, help="age: the target age, for rows without a `to` column")
    p.add_argument("--redo", action="store_true", help="run every item again, even those whose output exists")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--options", default="", metavar="'OPTIONS'",
                   help="options of the sub-command for every run, quoted as one argument")
    p.set_defaults(func=run)


# -- the items ------------------------------------------------------------------------------------------------
def _output_for(task: str, stem: str, out_dir: Path, to: float | None) -> Path:
    if task == "fit":
        return out_dir / f"{stem}.head"
    if task == "age":
        return out_dir / f"{stem}-{to:g}y.head"
    return out_dir / f"{stem}.pdf"


def _argv(task: str, source: Path, output: Path, row: dict, to: float | None) -> list[str]:
    argv = [task, str(source), "-o", str(output)]
    if task == "fit":
        argv += ["--metrics", str(output.with_suffix(".metrics.json")), "--quiet"]
        landmarks = row.get("landmarks") or ""
        beside = source.with_name(f"{source.stem}_landmarks.csv")
        if landmarks:
            argv += ["--landmarks", landmarks]
        elif beside.is_file():
            argv += ["--landmarks", str(beside)]
    elif task == "age":
        argv += ["--to", f"{to:g}", "--metrics", str(output.with_suffix(".metrics.json"))]
        for key in ("sex", "age"):
            if row.get(key):
                argv += [f"--{key}", str(row[key])]
    else:
        argv += ["--quiet"]
    return argv


def _target_age(row: dict, default: float | None, where: str) -> float:
    from workbench.core.errors import InputError

    text = row.get("to") or (None if default is None else str(default))
    if text is None:
        raise InputError(f"{where}: no target age; give --to or a `to` column in the manifest.")
    try:
        return float(text)
    except ValueError:
        raise InputError(f"{where}: the target age {text!r} is not a number.") from None


def _manifest_rows(path: Path) -> list[dict]:
    from workbench.core.errors import InputError

    try:
        with path.open(newline="", encoding="utf-8-sig") as fh:
            rows = [{(k or "").strip().lower(): (v or "").strip() for k, v in r.items()} for r in csv.DictReader(fh)]
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise InputError(f"{path}: cannot read the manifest ({exc}).") from None
    if not rows:
        raise InputError(f"{path}: the manifest has no rows.")
    column = next((c for c in MANIFEST_INPUT if c in rows[0]), None)
    if column is None:
        raise InputError(f"{path}: the manifest needs an input column (one of {', '.join(MANIFEST_INPUT)}); "
                         f"it has {', '.join(rows[0])}.")
    base = path.parent
    for r in rows:
        r["input"] = str((base / r[column]).resolve()) if r[column] else ""
        for key in ("output", "landmarks"):
            if r.get(key):
                r[key] = str((base / r[key]).resolve())
    return rows


def collect_items(task: str, source, out_dir, *, to: float | None = None, extra: list | None = None) -> list[Item]:
    """The batch's items: every file of the task's kinds in a folder (sorted), or every row of a CSV manifest."""
    from workbench.core.errors import InputError

    source, out_dir = Path(source), Path(out_dir)
    if source.is_dir():
        files = sorted(p for p in source.iterdir() if p.is_file() and p.name.lower().endswith(INPUT_SUFFIXES[task]))
        rows = [{"input": str(p.resolve())} for p in files]
        if not rows:
            raise InputError(f"{source}: no {task} inputs ({', '.join(INPUT_SUFFIXES[task])}) in this folder.")
    elif source.is_file() and source.suffix.lower() == ".csv":
        rows = _manifest_rows(source)
    else:
        raise InputError(f"{source}: not a folder or a CSV manifest.")
    items, seen = [], set()
    for n, row in enumerate(rows, 1):
        where = f"{source} row {n}" if source.is_file() else str(row["input"])
        if not row["input"]:
            raise InputError(f"{where}: the input is empty.")
        path = Path(row["input"])
        item_id = row.get("id") or path.stem
        if item_id in seen:
            raise InputError(f"{where}: the id {item_id!r} appears twice; give each row its own id.")
        seen.add(item_id)
        age_to = _target_age(row, to, where) if task == "age" else None
        output = Path(row["output"]) if row.get("output") else _output_for(task, item_id, out_dir, age_to)
        items.append(Item(item_id, str(path), str(output), _argv(task, path, output, row, age_to) + list(extra or [])))
    return items


# -- one item, in a worker ----------------------------------------------------------------------------------------
def _confidence(argv: list) -> str:
    """The fit's confidence from its metrics JSON, when the fit wrote one that carries it."""
    if "--metrics" not in argv:
        return ""
    try:
        metrics = json.loads(Path(argv[argv.index("--metrics") + 1]).read_text())
    except (OSError, ValueError):
        return ""
    value = metrics.get("confidence") if isinstance(metrics, dict) else None
    if isinstance(value, dict):
        value = value.get("score")
    return f"{value:.3f}" if isinstance(value, int | float) else ""


def run_item(argv: list) -> dict:
    """Run one sub-command in this process; never raises. outcome: ok, refused (Head Shop said why) or failed."""
    import importlib

    from workbench.core.errors import HeadShopError

    t0 = time.perf_counter()
    parser = argparse.ArgumentParser(prog="headshop")
    importlib.import_module(f"workbench.commands.{argv[0]}").register(parser.add_subparsers(dest="command"))
    err = io.StringIO()
    outcome, code, message = "ok", 0, ""
    try:
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
            args = parser.parse_args(argv)
            code = int(args.func(args) or 0)
        if code:
            outcome, message = "refused", f"exit code {code}"
    except HeadShopError as exc:
        outcome, code, message = "refused", 1, str(exc)
    except SystemExit as exc:                        # argparse: a bad option in the manifest or after --
        outcome, code = "refused", int(exc.code or 2)
        message = err.getvalue().strip().splitlines()[-1] if err.getvalue().strip() else "bad arguments"
    except Exception as exc:                         # a bug: reported in the summary, the batch goes on
        outcome, code, message = "failed", 1, f"{type(exc).__name__}: {exc}"
    warnings = [line.split("WARNING:", 1)[1].strip() for line in err.getvalue().splitlines() if "WARNING:" in line]
    if warnings:
        message = "; ".join(filter(None, [message, *warnings]))
    return {"outcome": outcome, "exit_code": code, "seconds": round(time.perf_counter() - t0, 2),
            "message": message, "confidence": _confidence(argv) if outcome == "ok" else ""}


# -- the batch ----------------------------------------------------------------------------------------------------
def write_summary(path: Path, rows: list[dict]) -> None:
    from workbench.core.io.atomic import atomic_open

    with atomic_open(path, "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=SUMMARY_COLUMNS)
        writer.writeheader()
        writer.writerows({k: r.get(k, "") for k in SUMMARY_COLUMNS} for r in rows)


@contextlib.contextmanager
def dask_client(scheduler: str | None, workers: int):
    """A client of ``scheduler``, or of a local cluster of ``workers`` one-thread processes (closed afterwards)."""
    from distributed import Client, LocalCluster

    from workbench.core.errors import InputError

    if scheduler:
        try:
            client = Client(scheduler, timeout="20s")
        except (OSError, TimeoutError) as exc:
            raise InputError(f"cannot reach the Dask scheduler {scheduler} ({exc}); check the address, or leave "
                             "out --scheduler for a local cluster.") from None
        with client:
            yield client
        return
    n = workers or os.cpu_count() or 1
    # One BLAS thread a worker: n workers on n cores, not n x n threads fighting for them.
    env = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
    with LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=None, env=env,
                      silence_logs=40) as cluster, Client(cluster) as client:
        yield client


def _bar(done: int, total: int, width: int = 30) -> str:
    filled = int(round(width * done / max(total, 1)))
    return "[" + "#" * filled + "." * (width - filled) + f"] {done}/{total}"


def run_batch(items: list[Item], summary: Path, *, scheduler: str | None = None, workers: int = 0,
              redo: bool = False, progress=None) -> list[dict]:
    """Run every item (skipping those whose output exists unless ``redo``); returns the summary rows."""
    from distributed import as_completed

    rows = {it.id: {**asdict(it), "outcome": "pending"} for it in items}
    todo = [it for it in items if redo or not Path(it.output).is_file()]
    for it in items:
        if it not in todo:
            rows[it.id].update(outcome="skipped", message="output exists (done earlier)")
    Path(summary).parent.mkdir(parents=True, exist_ok=True)
    for it in todo:
        Path(it.output).parent.mkdir(parents=True, exist_ok=True)
    write_summary(summary, list(rows.values()))
    done = len(items) - len(todo)
    if todo:
        with dask_client(scheduler, workers) as client:
            futures = {client.submit(run_item, it.argv, key=f"headshop-{it.id}-{time.time_ns()}", pure=False): it
                       for it in todo}
            for future in as_completed(futures):
                it = futures[future]
                try:
                    rows[it.id].update(future.result())
                except Exception as exc:             # the worker itself died (memory, kill): record, go on
                    rows[it.id].update(outcome="failed", exit_code="", message=f"worker lost: {exc}")
                done += 1
                write_summary(summary, list(rows.values()))
                if progress is not None:
                    progress(done, len(items), rows[it.id])
    return list(rows.values())


def run(args) -> int:
    from workbench.core.errors import InputError

    try:
        extra = shlex.split(args.options)
    except ValueError as exc:
        raise InputError(f"--options {args.options!r}: {exc}.") from None
    if args.workers < 0:
        raise InputError(f"--workers must be 0 (one per core) or more; got {args.workers}.")
    if args.task == "age" and args.to is None and not Path(args.input).is_file():
        raise InputError("batch age over a folder needs --to (the target age).")
    out_dir = Path(args.output)
    items = collect_items(args.task, args.input, out_dir, to=args.to, extra=extra)
    summary = Path(args.summary) if args.summary else out_dir / "summary.csv"

    def show(done, total, row):
        if not args.quiet:
            print(f"batch {args.task}: {_bar(done, total)}  {row['id']}: {row['outcome']} "
                  f"({row.get('seconds', 0)} s)", file=sys.stderr, flush=True)

    rows = run_batch(items, summary, scheduler=args.scheduler, workers=args.workers, redo=args.redo, progress=show)
    counts = {k: sum(r["outcome"] == k for r in rows) for k in ("ok", "skipped", "refused", "failed")}
    print(f"batch {args.task}: {len(rows)} item(s): " + ", ".join(f"{v} {k}" for k, v in counts.items())
          + f"; summary in {summary}")
    return 0 if counts["refused"] + counts["failed"] == 0 else 3
