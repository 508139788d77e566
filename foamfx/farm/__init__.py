"""Frame-parallel export and render, and foam wedges, on Dask (docs/farm.md).

``client``: where work runs (``--scheduler ADDRESS``, ``--workers N`` or in-process);
``tasks``: the functions workers run (pure functions of paths and plain options);
``run``: one stage of tasks with its progress bar and failure report;
``wedge``: one foam pass per combination of settings, rendered and compared.

The water simulation is not here: it is sequential in time and stays one process.
"""
