"""What numba compiles, and whether the on-disk cache already holds it.

Every foamfx kernel is ``cache=True`` (foamfx.core.jit): numba keeps its machine
code in ``__pycache__/*.nbi`` (the index) and ``*.nbc`` (the code) next to the
source (or under ``NUMBA_CACHE_DIR``), keyed by a hash of the whole source file
(numba 0.68; older versions used its modification time and size), the
function's bytecode and this machine's CPU: any edit of a kernel module, a
comment too, recompiles every kernel in it. A kernel found there loads in milliseconds; a
kernel that is not compiles on its first call, seconds each
(docs/performance.md has the table). This module

* finds the kernels (:func:`kernel_modules`, :func:`kernels`),
* tells whether a kernel has a usable cache entry for this CPU and source
  (:func:`is_cached`, :func:`uncached`),
* makes a stage or command say that it is compiling, at the first
  compilation, before it sits silent (:func:`announce_compiling`),
* records what compiles while some work runs, and for how long
  (:class:`CompileLog`, numba's ``numba:compile`` events).

It reads numba's cache index through numba's own ``Cache`` object of each
dispatcher (``_cache``, ``_index_key``, ``_cache_file._load_index``): private
names, checked against numba 0.60-0.68; if they change, :func:`is_cached`
answers None (unknown) and no notice is printed.
"""

import contextlib
import re
import sys
import time
from pathlib import Path

#: Packages whose modules may define kernels (through foamfx.core.jit).
PACKAGES = ("foamfx", "exporters")


_USES_JIT = re.compile(r"^from foamfx\.core\.jit import", re.MULTILINE)


def _package_roots():
    roots = {}
    for name in PACKAGES:
        module = sys.modules.get(name)
        if module is None:
            try:
                module = __import__(name)
            except ImportError:
                continue
        roots[name] = Path(module.__file__).parent
    return roots


def kernel_modules():
    """Names of the modules that define numba kernels: those whose source imports foamfx.core.jit."""
    names = []
    for package, root in _package_roots().items():
        for path in sorted(root.rglob("*.py")):
            try:
                text = path.read_text(encoding="utf-8")
            except OSError:
                continue
            if _USES_JIT.search(text):
                parts = path.relative_to(root).with_suffix("").parts
                parts = parts[:-1] if parts[-1] == "__init__" else parts
                names.append(".".join((package, *parts)))
    return names


def kernels(module):
    """The numba dispatchers defined in ``module`` (a module object), in name order."""
    from numba.core.registry import CPUDispatcher

    found = []
    for name, value in sorted(vars(module).items()):
        if isinstance(value, CPUDispatcher) and getattr(value.py_func, "__module__", None) == module.__name__:
            found.append(value)
    return found


def is_inlined(dispatcher):
    """True for an ``inline="always"`` helper: compiled inside its callers, never on its own."""
    return dispatcher.targetoptions.get("inline") == "always"


def is_cached(dispatcher):
    """True when numba's cache holds compiled code of ``dispatcher`` for this CPU and its current
    source (at least one signature), False when it does not, None when it cannot tell."""
    try:
        cache = dispatcher._cache
        codegen = dispatcher.targetctx.codegen()
        _, machine, code = cache._index_key(None, codegen)
        index = cache._cache_file._load_index()
    except Exception:  # numba's private names changed, an unreadable index: unknown, not a failure
        return None
    return any(key[1] == machine and key[2] == code for key in index)


def uncached(modules=None):
    """``[(module name, kernel name)]`` of the kernels (not inlined helpers) that will compile on
    their first call: no cache entry for this CPU and source. ``modules``: names, default the
    kernel modules imported so far."""
    if modules is None:
        wanted = set(kernel_modules())
        modules = [name for name in sorted(sys.modules) if name in wanted]
    missing = []
    for name in modules:
        module = sys.modules.get(name)
        if module is None:
            continue
        for dispatcher in kernels(module):
            if not is_inlined(dispatcher) and is_cached(dispatcher) is False and not dispatcher.overloads:
                missing.append((name, dispatcher.py_func.__name__))
    return missing


class _Listener:
    """numba.core.event.Listener's interface, without importing numba when this module is imported."""

    def notify(self, event):
        if event.is_start:
            self.on_start(event)
        elif event.is_end:
            self.on_end(event)


class _Announcer(_Listener):
    """Says once, at the first compilation while it is the innermost one installed, that kernels compile."""

    active = []  # installed announcers, innermost last

    def __init__(self, what, say):
        self.what, self.say, self.said = what, say, False

    def on_start(self, event):
        if self.said or not self.active or self.active[-1] is not self:
            return
        self.said = True
        self.say(f"{self.what}: compiling numba kernels first (not in the cache for this machine: "
                 "new install, changed source, another CPU or a rarely used option; one time; "
                 "`foamfx compile` does it ahead)")

    def on_end(self, event):
        pass


def _listening(listener):
    """numba's ``install_listener`` for ``numba:compile`` (numba imported here, not at import time)."""
    from numba.core import event

    if not isinstance(listener, event.Listener):  # numba asserts the type: register the class once
        event.Listener.register(type(listener))
    return event.install_listener("numba:compile", listener)


@contextlib.contextmanager
def announce_compiling(what, say=None):
    """While the block runs, the first numba compilation prints one line first (``say``, default
    stderr) naming ``what`` (a stage, a command): a run that compiles says so instead of sitting
    silent at 0 %. Nested, only the innermost speaks. Yields the announcer (``.said``)."""
    if say is None:
        def say(line):
            print(f"\n{line}" if sys.stderr.isatty() else line, file=sys.stderr, flush=True)
    announcer = _Announcer(what, say)
    _Announcer.active.append(announcer)
    try:
        with _listening(announcer):
            yield announcer
    finally:
        _Announcer.active.remove(announcer)


class CompileLog(_Listener):
    """Records every numba compilation while installed (``with CompileLog() as log:``).

    ``records``: one dict per compiled signature: module, kernel, signature,
    seconds (its own wall time: the time of kernels it compiled on the way, its
    callees, is theirs), cpu_seconds (the same in this thread's CPU time: numba
    compiles in the calling thread, so on a busy machine this is the figure
    that does not grow with the load) and total (wall, including callees).
    """

    def __init__(self):
        self.records = []
        self._stack = []
        self._context = None

    def on_start(self, event):
        self._stack.append([event.data["dispatcher"], event.data["args"], time.perf_counter(),
                            time.thread_time(), 0.0, 0.0])

    def on_end(self, event):
        if not self._stack:
            return
        dispatcher, args, start, cpu_start, inner, inner_cpu = self._stack.pop()
        total, cpu = time.perf_counter() - start, time.thread_time() - cpu_start
        if self._stack:
            self._stack[-1][4] += total
            self._stack[-1][5] += cpu
        func = dispatcher.py_func
        self.records.append({"module": func.__module__, "kernel": func.__qualname__, "signature": str(args),
                             "seconds": total - inner, "cpu_seconds": cpu - inner_cpu, "total": total,
                             "parallel": bool(dispatcher.targetoptions.get("parallel"))})

    def __enter__(self):
        self._context = _listening(self)
        self._context.__enter__()
        return self

    def __exit__(self, *exc):
        self._context.__exit__(*exc)
        self._context = None
        return False

    @property
    def seconds(self):
        return sum(r["seconds"] for r in self.records)

    @property
    def cpu_seconds(self):
        return sum(r["cpu_seconds"] for r in self.records)
