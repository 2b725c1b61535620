"""Compiled code is cached once per user and per content of its sources, not per checkout."""

from pathlib import Path

from biobot_cosim import compiled
from biobot_cosim.mechanics import implicit_step
from biobot_cosim.paths import COMPILED_CACHE_DIR


def test_the_compiled_step_is_cached_in_the_users_cache_by_content():
    assert compiled.LOCATOR_INSTALLED
    path = Path(implicit_step.step._cache._cache_path)
    assert COMPILED_CACHE_DIR in path.parents  # not a __pycache__ beside the checkout's sources
    # the folder is named after the content of the sources: another checkout of the same sources finds it
    assert path.name == f"mechanics-{compiled._folder_digest(Path(implicit_step.__file__).parent)}"
