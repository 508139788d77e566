"""Where a command's tasks run: a Dask scheduler, a local cluster for the run, or in-process.

Every command with frame- or wedge-parallel work adds :func:`add_farm_options`
and wraps its work in :func:`farm_client`, which yields a
``distributed.Client`` (or None for today's in-process run)::

    with farm_client(args, paths=[args.dir, args.out]) as client:
        render_shot(args.dir, args.out, client=client, ...)

Workers read and write the same paths as the command, so they need the same
file system at the same mount points; with ``--scheduler`` the paths are
checked on every worker before any task is sent (docs/farm.md).
"""

import contextlib
import logging
import os
from pathlib import Path

from foamfx.core.errors import FoamfxError

#: Seconds to wait for a scheduler to answer before giving up (an unreachable address fails fast).
CONNECT_TIMEOUT_S = 5
#: Seconds to wait for a scheduler to have at least one worker.
WORKER_TIMEOUT_S = 30


def add_farm_options(parser):
    """``--scheduler ADDRESS`` and ``--workers N`` (mutually exclusive)."""
    group = parser.add_mutually_exclusive_group()
    group.add_argument("--scheduler", metavar="ADDRESS",
                       help="run the tasks on a running Dask scheduler, e.g. tcp://farm01:8786 (the workers "
                            "need this machine's paths: docs/farm.md)")
    group.add_argument("--workers", type=int, metavar="N",
                       help="start N local worker processes for this run (default: run in this process)")


def _quiet_dask_logs():
    # Dask logs every worker start/stop and lost connection as warnings; foamfx reports what matters itself.
    for name in ("distributed", "distributed.nanny", "distributed.scheduler", "distributed.worker",
                 "distributed.core", "distributed.comm", "tornado"):
        logging.getLogger(name).setLevel(logging.CRITICAL)


def local_cluster(workers, threads=None):
    """A ``distributed.LocalCluster`` of ``workers`` processes, one task at a time each.

    Each worker's numba gets ``threads`` threads (default: the cores shared
    out, at least one), so N workers do not oversubscribe the machine.
    """
    from distributed import LocalCluster

    if workers < 1:
        raise FoamfxError(f"--workers: {workers} must be at least 1")
    threads = threads or max(1, (os.cpu_count() or 1) // workers)
    _quiet_dask_logs()
    return LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=":0",
                        silence_logs=logging.CRITICAL, env={"NUMBA_NUM_THREADS": str(threads)})


def connect(address, timeout=CONNECT_TIMEOUT_S):
    """A ``distributed.Client`` of the scheduler at ``address`` (FoamfxError when none answers)."""
    from distributed import Client
    from distributed.comm.addressing import parse_address, parse_host_port

    _quiet_dask_logs()
    try:  # a malformed address is refused before a Client exists (a half-made one complains at exit)
        scheme, location = parse_address(str(address))
        if scheme not in ("tcp", "tls"):
            raise ValueError(f"protocol {scheme!r}: foamfx connects over tcp:// or tls://")
        parse_host_port(location)
    except (ValueError, TypeError) as e:
        raise FoamfxError(f"--scheduler {address}: not a scheduler address like tcp://HOST:8786 ({e})") from None
    try:
        client = Client(address, timeout=timeout, set_as_default=False)
    except (OSError, TimeoutError, ValueError, TypeError) as e:
        reason = " ".join(str(e).split()) or type(e).__name__
        raise FoamfxError(f"--scheduler {address}: no Dask scheduler answers there ({reason})") from None
    try:
        client.wait_for_workers(1, timeout=WORKER_TIMEOUT_S)
    except (TimeoutError, OSError):
        client.close()
        raise FoamfxError(f"--scheduler {address}: the scheduler has no workers (start some with "
                          f"`dask worker {address}`)") from None
    return client


def _probe(inputs, outputs):
    """Run on a worker: the paths it cannot see or write (an empty list when all is well)."""
    import os as _os

    problems = [f"{p}: not found" for p in inputs if not _os.path.exists(p)]
    for p in outputs:
        probe = _os.path.join(p, f".foamfx_probe_{_os.getpid()}")
        try:
            with open(probe, "w"):
                pass
            _os.unlink(probe)
        except OSError as e:
            problems.append(f"{p}: not writable ({e.strerror or e})")
    return problems


def worker_problems(client, inputs=(), outputs=()):
    """``{worker address: [problem]}``: what each worker cannot see (inputs) or write (outputs folders)."""
    return client.run(_probe, [str(p) for p in inputs], [str(p) for p in outputs])


def check_paths(client, inputs=(), outputs=()):
    """Check on every worker that ``inputs`` exist and the ``outputs`` folders are writable.

    Inputs missing here are reported as such; the output folders are made
    here first. FoamfxError names the worker and the first path it lacks
    (the workers need a shared file system).
    """
    inputs = [Path(p).resolve() for p in inputs if p is not None]
    outputs = [Path(p).resolve() for p in outputs if p is not None]
    for p in inputs:  # missing here too: the command's own message, not the workers'
        if not p.exists():
            raise FoamfxError(f"{p}: no such file or directory")
    for p in outputs:
        p.mkdir(parents=True, exist_ok=True)
    for worker, problems in sorted(worker_problems(client, inputs, outputs).items()):
        if problems:
            raise FoamfxError(f"worker {worker}: {problems[0]} (workers need the same paths on a shared file "
                              f"system; docs/farm.md)")


@contextlib.contextmanager
def farm_client(args=None, *, scheduler=None, workers=None, threads=None, paths=(), outputs=()):
    """Yield the ``distributed.Client`` the options ask for, or None (in-process).

    ``args``: parsed arguments with ``scheduler``/``workers`` (``threads``
    optional), or give them as keywords. ``paths`` are read by the tasks and
    ``outputs`` written (folders); both are checked on a scheduler's workers.
    For ``foamfx run``: ``with farm_client(args) as client`` around the stages,
    passing ``client`` to ``render_shot``, ``export`` and ``run_wedges``.
    """
    if args is not None:
        scheduler = getattr(args, "scheduler", None) if scheduler is None else scheduler
        workers = getattr(args, "workers", None) if workers is None else workers
        threads = getattr(args, "threads", None) if threads is None else threads
    if scheduler and workers:
        raise FoamfxError("--scheduler, --workers: give one of them")
    if not scheduler and workers is None:
        yield None
        return
    if scheduler:
        client = connect(scheduler)
        try:
            check_paths(client, paths, outputs)
            yield client
        finally:
            client.close()
        return
    from distributed import Client

    with local_cluster(workers, threads) as cluster, Client(cluster, set_as_default=False) as client:
        yield client
