"""LocalStages: serving classes called in threads; any exception they raise is a StageError."""

import asyncio

import pytest

from gateway.local import LocalStages
from shared.client import StageError
from shared.service import BadInput
from shared.settings import Settings


class _Serving:
    class backend:  # noqa: N801 - stands in for a backend object
        name, model = "stub", "stub@1"

    def estimate(self, request):
        if request == "bad":
            raise BadInput("images", "empty batch")
        return f"depth of {request}"


def _stages() -> LocalStages:
    stages = LocalStages(Settings(), services=())
    stages.servings = {"depth": _Serving()}
    return stages


def test_calls_the_serving_method():
    assert asyncio.run(_stages().depth("x")) == "depth of x"


def test_a_serving_error_is_a_stage_error():
    with pytest.raises(StageError) as err:
        asyncio.run(_stages().depth("bad"))
    assert err.value.stage == "depth" and "BadInput" in err.value.message
    with pytest.raises(StageError) as err:
        asyncio.run(_stages().rollout("x"))   # world_model not loaded here
    assert err.value.stage == "world_model"


def test_readiness_names_each_backend():
    ready = asyncio.run(_stages().readiness())
    assert ready["depth"].ready and ready["depth"].model == "stub@1"


def test_stage_infos_are_what_the_service_would_answer():
    (info,) = asyncio.run(_stages().stage_infos()).values()
    assert info.service == "depth" and info.backend == "stub" and (info.model_name, info.model_version) == ("stub", "1")
    assert info.spec.name == "kitchen" and info.precision is None
    assert [t.name for t in info.inputs] == ["images"] and info.outputs   # services.depth.app.info_io
