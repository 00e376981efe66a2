"""Settings through pydantic-settings: the same variables, the same messages, flags over both."""

from __future__ import annotations

import pytest

from viapoint.service.settings import ENVIRONMENT, Settings


@pytest.fixture(autouse=True)
def clean_environment(monkeypatch):
    for variable in [*ENVIRONMENT.values(), "VIAPOINT_HOST", "VIAPOINT_PORT", "VIAPOINT_WORKERS"]:
        monkeypatch.delenv(variable, raising=False)


def test_defaults_then_variables_then_flags(monkeypatch, tmp_path):
    assert Settings.from_env().db_path == "viapoint-jobs.db"
    key = tmp_path / "key"
    key.write_text("from-file\n")
    for variable, value in (("VIAPOINT_DB", "env.db"), ("VIAPOINT_DASK", "tcp://127.0.0.1:8786"),
                            ("VIAPOINT_JOB_TIME_LIMIT", "1.5"), ("VIAPOINT_MAX_BODY", "2000"),
                            ("VIAPOINT_RETENTION", "60"), ("VIAPOINT_WORKER_NICENESS", "0"),
                            ("VIAPOINT_CORS_ORIGINS", "http://a.test, http://b.test"),
                            ("VIAPOINT_API_KEY", "from-env"), ("VIAPOINT_API_KEY_FILE", str(key))):
        monkeypatch.setenv(variable, value)
    settings = Settings.from_env(port=9001, db_path=None)
    assert (settings.db_path, settings.dask_address, settings.port) == ("env.db", "tcp://127.0.0.1:8786", 9001)
    assert (settings.job_time_limit_s, settings.max_body_bytes, settings.retention_s) == (1.5, 2000, 60.0)
    assert type(settings.max_body_bytes) is int and settings.worker_niceness == 0
    assert settings.cors_origins == ("http://a.test", "http://b.test")
    assert settings.api_key == "from-file"  # the key file wins over the variable
    assert Settings.from_env(db_path="flag.db").db_path == "flag.db"


@pytest.mark.parametrize(("variable", "value", "message"), [
    ("VIAPOINT_JOB_TIME_LIMIT", "soon", "VIAPOINT_JOB_TIME_LIMIT: must be a number, got 'soon'"),
    ("VIAPOINT_MAX_BATCH_JOBS", "0", "VIAPOINT_MAX_BATCH_JOBS: must be > 0, got '0'"),
    ("VIAPOINT_RETENTION", "-5", "VIAPOINT_RETENTION: must be > 0, got '-5'"),
    ("VIAPOINT_IDEMPOTENCY_TTL", "nan", "VIAPOINT_IDEMPOTENCY_TTL: must be > 0, got 'nan'"),
    ("VIAPOINT_WORKER_NICENESS", "20", "VIAPOINT_WORKER_NICENESS: must be an integer 0-19, got '20'"),
    ("VIAPOINT_WORKER_NICENESS", "-1", "VIAPOINT_WORKER_NICENESS: must be an integer 0-19, got '-1'"),
])
def test_a_bad_variable_is_named_with_its_reason(monkeypatch, variable, value, message):
    monkeypatch.setenv(variable, value)
    with pytest.raises(ValueError) as caught:
        Settings.from_env()
    assert str(caught.value) == message


def test_an_unreadable_key_file_is_named(tmp_path):
    with pytest.raises(ValueError, match="--api-key-file: cannot read"):
        Settings.from_env(api_key_file=str(tmp_path / "missing"))
    (tmp_path / "empty").write_text("  \n")
    with pytest.raises(ValueError, match="is empty"):
        Settings.from_env(api_key_file=str(tmp_path / "empty"))
