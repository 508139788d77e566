"""What is in a cache, a USD file or a VDB file (``foamfx inspect``), for the CLI and scripts.

    from foamfx.inspect import inspect_path, attribute_stats
    report = inspect_path("out/demo")                 # a shot, a cache, a .usda or a .vdb
    report["caches"]["water"]["stats"]["omega"]["max"]
"""

from foamfx.inspect.report import histogram, inspect_cache, inspect_path
from foamfx.inspect.stats import attribute_stats

__all__ = ["inspect_path", "inspect_cache", "histogram", "attribute_stats"]
