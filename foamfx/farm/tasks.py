"""The functions a Dask worker runs: pure functions of paths and plain options.

Each writes its files atomically and is idempotent, so Dask may run a task
again after its worker died (it does, up to ``distributed.scheduler.allowed-failures``
times) and the files come out the same. Results are small (paths, counts).
"""


def render_frame(plan, frame):
    """PNG of ``frame`` of a :class:`foamfx.render.job.RenderPlan`; returns its path as text."""
    from foamfx.render import job

    return str(job.render_frame(plan, frame))


def export_frame(plan, frame, force=False):
    """The files of ``frame`` of an :class:`foamfx.exporters.pipeline.ExportPlan`; ``[(format, written)]``."""
    from foamfx.exporters import pipeline

    return pipeline.export_frame(plan, frame, force)


def foam_wedge(wedge, force=False):
    """The foam pass of one :class:`foamfx.farm.wedge.Wedge`; returns its manifest's diagnostics table."""
    from foamfx.farm import wedge as wedges

    return wedges.run_wedge_foam(wedge, force)
