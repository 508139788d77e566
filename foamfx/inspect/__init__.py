"""What is in a cache, a USD file or a VDB file (``foamfx inspect``), for the CLI and scripts."""
