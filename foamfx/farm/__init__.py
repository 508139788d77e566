"""Frame-parallel export and render, and foam wedges, on Dask (docs/farm.md).

``client``: where work runs (``--scheduler ADDRESS``, ``--workers N`` or in-process);
``stage``: one stage of tasks with its progress bar and failure report, and
:func:`~foamfx.farm.stage.task_runner`, what render and export take to run their frames on it;
``wedge``: one foam pass per combination of settings, rendered and compared.

The tasks are the stages' own functions (``render.job.render_frame``,
``exporters.pipeline.export_frame``, ``wedge.run_wedge_foam``): pure functions
of paths and plain options; render and export never import the farm.

The water simulation is not here: it is sequential in time and stays one process.
"""
