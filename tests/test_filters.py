"""The start-up-free running filters agree with scipy.ndimage's."""

import numpy as np
import pytest
from scipy.ndimage import correlate1d, maximum_filter1d, minimum_filter1d

from steadyframe._filters import correlate, running_extreme


@pytest.mark.parametrize("n", [1, 2, 5, 31, 240])
@pytest.mark.parametrize("radius", [1, 4, 15, 40])
def test_running_extreme_matches_scipy(n, radius):
    v = np.random.default_rng(n * 100 + radius).normal(size=n)
    assert np.array_equal(running_extreme(v, radius, below=True), minimum_filter1d(v, 2 * radius + 1, mode="nearest"))
    assert np.array_equal(running_extreme(v, radius, below=False), maximum_filter1d(v, 2 * radius + 1, mode="nearest"))


@pytest.mark.parametrize("n", [1, 3, 17, 240])
@pytest.mark.parametrize("radius", [1, 7, 30])
def test_correlate_matches_scipy(n, radius):
    rng = np.random.default_rng(n + radius)
    v, w = rng.normal(size=n), rng.random(2 * radius + 1)  # an asymmetric kernel: orientation matters
    assert np.allclose(correlate(v, w, ends="nearest"), correlate1d(v, w, mode="nearest"), atol=1e-12, rtol=0)
    assert np.allclose(correlate(v, w, ends="zero"), correlate1d(v, w, mode="constant", cval=0.0), atol=1e-12, rtol=0)


def test_adaptive_run_does_not_import_scipy(shaky_clip, tmp_path):
    """The adaptive border's path (Gaussian smoother, KLT) leaves scipy out of the start-up (the default
    ``fit`` border's program needs scipy.sparse)."""
    import subprocess
    import sys

    run = ("import sys, steadyframe\n"
           f"steadyframe.stabilize(r'{shaky_clip['shaky']}', r'{tmp_path / 'out.mp4'}', border='adaptive')\n"
           "print(sorted(m for m in sys.modules if m.split('.')[0] == 'scipy'))\n")
    out = subprocess.run([sys.executable, "-c", run], check=True, capture_output=True, text=True).stdout
    assert out.strip().splitlines()[-1] == "[]"
