"""foamfx benchmarks: ``python -m benchmarks NAME [options] [--json PATH]``."""
