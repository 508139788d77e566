"""``foamfx compile``: compile every numba kernel into the cache now, not at first use (foamfx.warmup)."""

from foamfx import cli_common


def register(sub):
    p = sub.add_parser("compile", help="compile the numba kernels once, ahead of the first run (set-up does it)",
                       description="Compile every foamfx numba kernel into numba's cache (__pycache__ beside "
                                   "the sources) by running tiny real work in two processes, so later "
                                   "commands start at once; with everything compiled already it takes "
                                   "seconds. `make venv` runs it.")
    p.add_argument("--jobs", type=int, default=2, choices=(1, 2), help="processes to compile in (default 2)")
    cli_common.add_quiet(p)
    p.set_defaults(func=_compile)


def _compile(args):
    from foamfx.warmup import warm_up

    status, _ = warm_up(jobs=args.jobs, quiet=args.quiet)
    return status
