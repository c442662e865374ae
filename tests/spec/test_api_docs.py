"""An API worth reading, on all six processes: every numeric field of every OpenAPI schema says its unit, and
404, 405, 413, 422 and 503 answer the same ErrorResponse body (with the request id)."""

from __future__ import annotations

import re

import pytest
from fastapi.testclient import TestClient

from gateway.app import create_app as create_gateway
from gateway.stages import STAGE_SERVICES
from shared.contracts import ErrorResponse
from shared.settings import Settings
from tests.auth_fixtures import SERVICE_HEADERS
from tests.spec.test_info import FakeBackend, _apps

ROUTES = {"world_model": "/v1/rollout", "segmentation": "/v1/segment", "inpainting": "/v1/inpaint",
          "depth": "/v1/depth", "verifier": "/v1/verify"}
# A unit, or what makes a number dimensionless (a count, an index, a score, a fraction, a shape letter).
UNIT = re.compile(r"\b(ms|s|seconds|milliseconds|px|pixels?|m|metres|bytes|elements|0\.\.1|0/1|\[0, 1\]|number of|"
                  r"index|ids?|steps?|plans?|values|entries|fraction|ratio|score|units?|[HWKTAN])\b", re.I)


def _numeric(prop: dict) -> bool:
    alternatives = [prop, *prop.get("anyOf", [])]
    types = {a.get("type") for a in alternatives} | {a.get("items", {}).get("type") for a in alternatives}
    return bool(types & {"number", "integer"})


@pytest.mark.parametrize("service", ("gateway", *STAGE_SERVICES))
def test_every_numeric_field_says_its_unit(service):
    create = create_gateway if service == "gateway" else _apps()[service]
    schema = create(Settings()).openapi()
    unitless = [f"{name}.{prop}: {value.get('description')!r}" for name, component in schema["components"]["schemas"].items()
                for prop, value in component.get("properties", {}).items()
                if _numeric(value) and not UNIT.search(value.get("description", ""))]
    assert unitless == []


@pytest.mark.parametrize("service", STAGE_SERVICES)
def test_every_error_status_of_a_stage_has_the_same_shape(service):
    route = ROUTES[service]
    app = _apps()[service](Settings(max_body_mb=0.01))
    client = TestClient(app, headers=SERVICE_HEADERS)        # no lifespan: the backend is not loaded (503)
    answers = {503: client.post(route, json={})}
    app.state.backend = FakeBackend()
    answers.update({
        404: client.get("/v1/nothing"),
        405: client.get(route),
        413: client.post(route, content=b"{" + b" " * 20_000 + b"}", headers={"content-type": "application/json"}),
        422: client.post(route, json={}),
    })
    for status, response in answers.items():
        assert response.status_code == status, (status, response.text)
        body = ErrorResponse.model_validate(response.json())
        assert body.error and body.detail and body.request_id == response.headers["x-request-id"], (status, body)
    assert answers[422].json()["detail"][0]["message"] == "Field required"       # names the missing field
    assert answers[404].json()["detail"][0]["field"] == "path"
