"""One stage of tasks on a Dask cluster: submit, show progress, collect failures.

:func:`run_stage` is the farm's only loop over futures, so every command shows
the same progress (one bar per stage: tasks done / total) and reports a
failure the same way: one line naming the stage, the task (frame or wedge)
and its error, and a non-zero exit (:class:`TaskError`). The tasks that did
finish have written complete files; a re-run skips them.
"""

import sys
import uuid

from foamfx.core.errors import FoamfxError


class TaskError(FoamfxError):
    """Tasks of a stage failed; the message names the first one and its error.

    Exit status 2 when that error was bad input (a FoamfxError; 3 for
    NaN/Inf), 1 when it was anything else.
    """

    def __init__(self, message, exit_status=1):
        super().__init__(message)
        self.exit_status = exit_status


def _one_line(error):
    text = " ".join(str(error).split())
    if isinstance(error, FoamfxError):
        return text or type(error).__name__
    return f"{type(error).__name__}: {text}" if text else type(error).__name__


def task_runner(client, quiet=False):
    """What render_shot / export take as ``run_tasks``: every task on ``client``; None without a client."""
    if client is None:
        return None

    def run_tasks(stage, fn, arglists, names):
        return run_stage(client, stage, fn, arglists, names, quiet=quiet)

    return run_tasks


def run_stage(client, stage, fn, arglists, names, quiet=False):
    """Run ``fn(*args)`` for each of ``arglists`` on ``client``; returns the results in order.

    ``names`` label the tasks in error messages ("frame 12", "wedge 03").
    Every task runs to the end (a failed frame does not stop the others);
    then a failure raises :class:`TaskError`.
    """
    from distributed import as_completed
    from tqdm import tqdm

    if not arglists:
        return []
    token = uuid.uuid4().hex[:8]
    futures = [client.submit(fn, *args, key=f"foamfx-{stage}-{i}-{token}", pure=False)
               for i, args in enumerate(arglists)]
    index = {f.key: i for i, f in enumerate(futures)}
    results = [None] * len(futures)
    failures = []
    bar = tqdm(total=len(futures), desc=stage, unit="task", file=sys.stderr, disable=quiet)
    try:
        for future in as_completed(futures, loop=client.loop):
            i = index[future.key]
            if future.status == "finished":
                results[i] = future.result()
            elif future.status == "error":
                failures.append((i, future.exception()))
            else:
                failures.append((i, RuntimeError(f"task {future.status}")))
            bar.update(1)
    except BaseException:
        client.cancel(futures)
        raise
    finally:
        bar.close()
    if failures:
        i, error = min(failures, key=lambda item: item[0])
        status = error.exit_status if isinstance(error, FoamfxError) else 1
        more = f" ({len(failures)} of {len(futures)} tasks failed)" if len(failures) > 1 else ""
        raise TaskError(f"{stage} {names[i]}: {_one_line(error)}{more}", status)
    return results
