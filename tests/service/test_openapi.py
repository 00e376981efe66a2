"""Every JSON answer of the service has a model in its OpenAPI document (schemathesis, in
``make test-slow``, then checks real answers against them)."""

from __future__ import annotations

from viapoint.service.app import create_app
from viapoint.service.settings import Settings


def test_every_json_route_names_its_response_model(tmp_path):
    document = create_app(Settings(db_path=str(tmp_path / "jobs.db"))).openapi()
    untyped, typed = [], 0
    for path, operations in document["paths"].items():
        for method, operation in operations.items():
            for status, response in operation["responses"].items():
                schema = response.get("content", {}).get("application/json", {}).get("schema")
                if not status.startswith("2") or schema is None:
                    continue
                schema = schema.get("items", schema)
                if "$ref" in schema:
                    schema = document["components"]["schemas"][schema["$ref"].rsplit("/", 1)[-1]]
                if not schema.get("properties"):
                    untyped.append(f"{method.upper()} {path} {status}")
                else:
                    typed += 1
    assert not untyped, untyped
    assert typed >= 14
    models = document["components"]["schemas"]
    for name in ("JobPage", "JobDetail", "BatchDetail", "Health", "OptimizerInfo"):
        assert models[name]["properties"], name
