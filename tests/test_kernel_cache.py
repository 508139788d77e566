"""numba's on-disk cache as foamfx uses it: found after one compilation, missed (and said so) when the
source changed or the cache is empty; and after the warm-up a tiny run compiles nothing."""

import os
import subprocess
import sys
import textwrap

from helpers import ROOT, SCENES, foamfx_cli

#: Run in a fresh process: import a kernel module from sys.argv[1], report whether its kernel is
#: cached, call it under the compile announcer, report what was said and numba's cache hits.
PROBE = textwrap.dedent("""
    import json, sys
    sys.path.insert(0, sys.argv[1])
    import numpy as np
    from foamfx.core import kernel_cache
    import probe_kernels
    kernel = probe_kernels.scaled_sum
    before = kernel_cache.is_cached(kernel)
    missing = kernel_cache.uncached(["probe_kernels"])
    said = []
    with kernel_cache.announce_compiling("[1/1] probe", said.append):
        value = kernel(np.arange(4.0), 2.0)
    print(json.dumps({"cached_before": before, "missing": missing, "said": said, "value": value,
                      "hits": sum(kernel.stats.cache_hits.values()),
                      "misses": sum(kernel.stats.cache_misses.values())}))
""")

KERNELS = textwrap.dedent('''
    from foamfx.core.jit import njit, njit_inline


    @njit_inline
    def _twice(a):
        return 2.0 * a


    @njit
    def scaled_sum(x, s):
        """sum(x) * s (a probe of the cache)."""
        total = 0.0
        for i in range(x.shape[0]):
            total += _twice(x[i])
        return 0.5 * total * s
''')


def _probe(folder, cache):
    import json

    env = {**os.environ, "NUMBA_CACHE_DIR": str(cache)}
    done = subprocess.run([sys.executable, "-c", PROBE, str(folder)], capture_output=True, text=True,
                          env=env, cwd=ROOT, timeout=300)
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout)


def test_a_compiled_kernel_is_found_in_the_cache_and_a_changed_source_compiles_again_and_says_so(tmp_path):
    source = tmp_path / "probe_kernels.py"
    source.write_text(KERNELS)
    cache = tmp_path / "numba_cache"

    first = _probe(tmp_path, cache)  # empty cache: compiles, and the stage says so before
    assert first["value"] == 12.0
    assert first["cached_before"] is False and first["missing"] == [["probe_kernels", "scaled_sum"]]
    assert first["misses"] == 1 and first["hits"] == 0
    assert len(first["said"]) == 1 and first["said"][0].startswith("[1/1] probe: compiling numba kernels first")

    again = _probe(tmp_path, cache)  # a later process: loaded from the cache, nothing said
    assert again["cached_before"] is True and again["missing"] == []
    assert again["hits"] == 1 and again["misses"] == 0 and again["said"] == []

    source.write_text(KERNELS + "# edited\n")  # the source changed (numba keys its index on the file's hash)
    changed = _probe(tmp_path, cache)
    assert changed["cached_before"] is False and changed["misses"] == 1 and len(changed["said"]) == 1


def test_after_the_warm_up_a_tiny_run_into_a_new_folder_compiles_nothing(tmp_path):
    # the warm-up's own work (its solver group: the tiny dam break through every stage) ...
    warm = subprocess.run([sys.executable, "-m", "foamfx.cli.compile", "--group", "solver", "--folder", str(tmp_path)],
                          capture_output=True, text=True, cwd=ROOT, timeout=1200)
    assert warm.returncode == 0, warm.stdout + warm.stderr
    # ... then the README's command in a new process, with progress lines: every stage starts, none compiles
    done = foamfx_cli("run", SCENES / "dam_break.toml", "--preset", "tiny", "--out", tmp_path / "again")
    assert done.returncode == 0, done.stderr
    for stage in ("[1/4] sim", "[2/4] foam", "[3/4] export", "[4/4] render"):
        assert stage in done.stderr
    assert "compiling numba kernels" not in done.stderr, done.stderr
