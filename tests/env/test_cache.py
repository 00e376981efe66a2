"""Numba's cache follows every kernel source: an edit of a callee's file is a new cache."""

from __future__ import annotations

from numba import config

from viapoint.env.core import cache
from viapoint.env.core.cache import key_cache_to_sources, sources_digest


def test_an_edit_of_any_source_moves_the_cache(tmp_path):
    (tmp_path / "distance.py").write_text("def gap(): return 1.0\n")
    (tmp_path / "evaluate.py").write_text("from distance import gap\n")
    before = sources_digest(tmp_path)
    (tmp_path / "distance.py").write_text("def gap(): return 2.0\n")  # only the callee's file
    edited = sources_digest(tmp_path)
    assert edited != before
    (tmp_path / "notes.txt").write_text("not a source")
    assert sources_digest(tmp_path) == edited


def test_the_kernels_cache_under_their_sources_digest_and_a_users_directory_stands(tmp_path, monkeypatch):
    assert config.CACHE_DIR.endswith(f"numba-{sources_digest(cache.Path(cache.__file__).parent)}")
    monkeypatch.setattr(config, "CACHE_DIR", "")
    key_cache_to_sources(tmp_path)
    assert str(tmp_path / "__pycache__" / f"numba-{sources_digest(tmp_path)}") == config.CACHE_DIR
    monkeypatch.setattr(config, "CACHE_DIR", "/chosen/by/the/user")
    key_cache_to_sources(tmp_path)
    assert config.CACHE_DIR == "/chosen/by/the/user"
