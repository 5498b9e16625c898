import os
import subprocess
import sys

import pytest

from sanet.sim.render import gl_context_class


def test_importing_the_simulator_sets_nothing():
    env = {k: v for k, v in os.environ.items() if k != "MUJOCO_GL"}
    code = (
        "import os, sanet.sim, sanet.sim.generator, sanet.sim.patrol, sanet.sim.render\n"
        "assert 'MUJOCO_GL' not in os.environ, os.environ['MUJOCO_GL']\n"
    )
    r = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr[-2000:]


def test_rendering_picks_egl_where_the_caller_chose_nothing(monkeypatch):
    monkeypatch.delenv("MUJOCO_GL", raising=False)
    cls = gl_context_class()
    assert os.environ["MUJOCO_GL"] == "egl" and cls.__module__ == "mujoco.egl"
    monkeypatch.setenv("MUJOCO_GL", "vulkan")  # a choice is kept (and checked), not replaced
    with pytest.raises(ValueError, match="MUJOCO_GL='vulkan'"):
        gl_context_class()
    assert os.environ["MUJOCO_GL"] == "vulkan"
