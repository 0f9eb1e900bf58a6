"""The kernels' numba cache: one shared folder per version of their sources."""

from __future__ import annotations

from pathlib import Path

import numba

from uav_perception_env import _numba_cache, kernels
from uav_perception_env.lane_integrator import lane_integrator


def test_the_kernels_cache_in_the_folder_of_their_sources_digest():
    expected = str(_numba_cache.cache_root() / kernels.SOURCES_DIGEST[:16])
    for dispatcher in (kernels.prepare_worlds, kernels.finish_worlds, kernels.observe_worlds,
                       lane_integrator(4).step_blocks, lane_integrator(4).integrate_lanes):
        locator = dispatcher._cache._impl.locator
        assert isinstance(locator, _numba_cache.SharedCacheLocator)
        assert locator.get_cache_path() == expected


def test_cache_root_is_numba_cache_dir_else_the_user_cache(monkeypatch, tmp_path):
    monkeypatch.setattr(numba.config, "CACHE_DIR", str(tmp_path / "numba"))
    assert _numba_cache.cache_root() == tmp_path / "numba"
    monkeypatch.setattr(numba.config, "CACHE_DIR", "")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert _numba_cache.cache_root() == tmp_path / "xdg" / "uav_perception_env" / "numba"


def test_functions_outside_the_package_keep_numbas_locators(tmp_path):
    def f(x):
        return x

    assert _numba_cache.SharedCacheLocator.from_function(f, str(Path(__file__))) is None
    assert _numba_cache.SharedCacheLocator.from_function(f, str(Path(kernels.__file__))) is not None


def test_compile_notice_speaks_only_while_numba_compiles(capsys):
    import time

    with _numba_cache.compile_notice("a fast thing", after=0.5):
        pass
    with _numba_cache.compile_notice("a slow thing that compiles nothing", after=0.05):
        time.sleep(0.3)
    assert capsys.readouterr().err == ""

    @numba.njit
    def inc(x):
        return x + 1

    with _numba_cache.compile_notice("a compiled thing", after=0.0, every=0.05):
        assert inc(1) == 2  # compiles (no cache)
        time.sleep(0.3)
    err = capsys.readouterr().err
    assert "compiling a compiled thing" in err and "compiled a compiled thing in" in err
