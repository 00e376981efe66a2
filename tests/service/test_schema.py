"""schemathesis against the service's own OpenAPI schema: every check, 100 examples per operation.

With a key the schema declares it and schemathesis also checks that requests without
it, or with a wrong one, get 401; without a key the schema asks for none.  One
setting departs from schemathesis' defaults: a schema-valid ``POST /jobs``,
``POST /batches`` or ``GET /jobs/{id}/export`` may get 422, because some rules span
fields (or the request and the stored job) and cannot be written in JSON Schema (a
variant must be one of its scenario's, an inline scenario must be plannable, ``workers``
at most the machine's cores; an export's rate times the job's duration bounded, a
retimed export only for a problem with limits).  Every other operation
keeps the default, and every other check runs as shipped.

The schema links every response that names a job or a batch to the operations taking its
id (``service.app._add_links``), so schemathesis' stateful phase follows created jobs and
batches to their routes instead of meeting only 404s with random ids.
"""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

CONFIG = """\
max-stream-events = 5

[[operations]]
include-method = "POST"
include-path-regex = "^/(jobs|batches)$"
checks.positive_data_acceptance.expected-statuses = ["2XX", "401", "404", "409", "422"]

[[operations]]
include-method = "GET"
include-path-regex = "^/jobs/[^/]+/export$"
checks.positive_data_acceptance.expected-statuses = ["2XX", "401", "404", "409", "422"]
"""


@pytest.mark.slow  # 85 s: `make test-slow`, which CI runs after `make test`
@pytest.mark.parametrize("keyed", [True, False], ids=["with-key", "without-key"])
def test_schemathesis_all_checks_pass(server_factory, tmp_path, keyed):
    key = "schema-test-key-7f3a"
    (tmp_path / "key").write_text(key)
    (tmp_path / "schemathesis.toml").write_text(CONFIG)
    server = server_factory("--workers", "1", *(["--api-key-file", str(tmp_path / "key")] if keyed else []))
    schemathesis = Path(sys.executable).with_name("schemathesis")
    result = subprocess.run(
        [str(schemathesis), "--config-file", str(tmp_path / "schemathesis.toml"), "run", f"{server.url}/openapi.json",
         *(["-H", f"X-API-Key: {key}"] if keyed else []),
         # no response-time limit beyond the request timeout: a figure or GIF renders for seconds on a
         # loaded machine, and speed is measured by `make bench`, not asserted in a test
         "--checks", "all", "--max-response-time", "30", "--max-examples", "100", "--request-timeout", "30",
         "--seed", "1"],
        capture_output=True, text=True, timeout=600, cwd=tmp_path,
    )
    assert result.returncode == 0, result.stdout[-4000:] + result.stderr[-2000:]
    links = re.search(r"API Links:\s+(\d+) covered / (\d+) selected", result.stdout)
    assert links and int(links.group(2)) >= 20, result.stdout[-4000:]  # every id route is linked
    assert int(links.group(1)) >= 3, result.stdout[-4000:]  # and real ids reached several of them
    with server.client(**({"X-API-Key": key} if keyed else {})) as client:
        assert client.get("/health").status_code == 200  # still serving
        # the stateful phase made real batches (from the schema's example: generated configs mostly
        # break cross-field rules), so the batch routes met real ids, not only 404s
        assert client.get("/batches").json()["total"] >= 1
        assert ("securitySchemes" in client.get("/openapi.json").json()["components"]) == keyed
