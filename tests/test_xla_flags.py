"""The import-time XLA flag follows its documented rules (never overrides the user)."""

import os

import jaxlib

from gearpd_jax import xla_flags as _xla_flags


def test_flag_appended_once_and_user_flags_kept(monkeypatch):
    monkeypatch.delenv("GEARPD_KEEP_XLA_FLAGS", raising=False)
    monkeypatch.setenv("XLA_FLAGS", "--xla_force_host_platform_device_count=2")
    appended = _xla_flags.configure()
    flags = os.environ["XLA_FLAGS"]
    assert appended == jaxlib.__version__.startswith(_xla_flags._KNOWN_JAXLIB)
    assert flags.startswith("--xla_force_host_platform_device_count=2")
    assert _xla_flags.configure() is False  # already there: not appended twice
    assert flags.count("ynn_fusion_type") == (1 if appended else 0)


def test_opt_out_and_user_choice_respected(monkeypatch):
    monkeypatch.setenv("GEARPD_KEEP_XLA_FLAGS", "1")
    monkeypatch.setenv("XLA_FLAGS", "")
    assert _xla_flags.configure() is False
    assert os.environ["XLA_FLAGS"] == ""
    monkeypatch.delenv("GEARPD_KEEP_XLA_FLAGS")
    monkeypatch.setenv("XLA_FLAGS", "--xla_cpu_experimental_ynn_fusion_type=")
    assert _xla_flags.configure() is False
    assert os.environ["XLA_FLAGS"] == "--xla_cpu_experimental_ynn_fusion_type="


def test_cli_compilation_cache_rules(monkeypatch, tmp_path):
    import jax

    from gearpd_jax.cli import app as cli

    before = jax.config.jax_compilation_cache_dir
    monkeypatch.setenv("GEARPD_NO_CACHE", "1")
    assert cli.enable_compilation_cache() is None
    monkeypatch.delenv("GEARPD_NO_CACHE")
    monkeypatch.setenv("JAX_COMPILATION_CACHE_DIR", str(tmp_path / "users"))
    assert cli.enable_compilation_cache() is None  # the user's own JAX setting wins
    monkeypatch.delenv("JAX_COMPILATION_CACHE_DIR")
    monkeypatch.setenv("GEARPD_CACHE_DIR", str(tmp_path / "cache"))
    try:
        path = cli.enable_compilation_cache()
        assert path == str(tmp_path / "cache") and os.path.isdir(path)
        assert jax.config.jax_compilation_cache_dir == path
    finally:
        jax.config.update("jax_compilation_cache_dir", before)
