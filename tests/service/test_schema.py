"""schemathesis against the service's own OpenAPI schema: no 5xx, no schema violations."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path


def test_schemathesis_finds_no_server_errors(server_factory, tmp_path):
    server = server_factory("--workers", "1")
    schemathesis = Path(sys.executable).with_name("schemathesis")
    result = subprocess.run(
        [str(schemathesis), "run", f"{server.url}/openapi.json",
         "--checks", "not_a_server_error,response_schema_conformance,content_type_conformance",
         "--max-examples", "12", "--request-timeout", "30", "--seed", "1",
         "--exclude-path", "/jobs/{job_id}/events"],
        capture_output=True, text=True, timeout=600, cwd=tmp_path,
    )
    assert result.returncode == 0, result.stdout[-4000:] + result.stderr[-2000:]
    with server.client() as client:
        assert client.get("/health").status_code == 200  # still serving
