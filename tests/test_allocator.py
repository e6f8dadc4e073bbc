"""The allocator setting of :mod:`jaxsph.allocator` (issue #14)."""

import os
import platform
import subprocess
import sys

import pytest

from jaxsph import allocator


@pytest.mark.skipif(platform.system() != "Linux" or platform.libc_ver()[0] != "glibc", reason="glibc only")
def test_keep_heap_on_glibc_and_switch_off():
    """``keep_heap`` takes effect on glibc (and stays on); with
    ``JAXSPH_MALLOC=system`` it leaves the allocator alone."""
    assert allocator.keep_heap() and allocator.keep_heap()
    code = "from jaxsph import allocator; print(allocator.keep_heap())"
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    env = {**os.environ, "JAXSPH_MALLOC": "system", "PYTHONPATH": root}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, check=True)
    assert out.stdout.strip() == "False"
