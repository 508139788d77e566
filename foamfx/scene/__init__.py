"""Scene files as data: the TOML schema and its typed, frozen models.

``model`` (the scene and ``load_scene``), ``shapes`` (fluids, emitters,
colliders, rigid motion), ``cameras``, ``foam`` (the ``[foam]`` section),
``outputs`` (``[export]`` and ``[render]``).
"""
