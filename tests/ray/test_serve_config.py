"""deploy/ray/serve_config.yaml agrees with the service registry (without Ray), and is a valid Serve
config whose builder makes each service's deployment (with Ray installed; skipped without it)."""

from __future__ import annotations

import copy

import pytest

from reoi import ray_config
from reoi.ray_config import RayConfigError, check_against_registry, load, route_prefix
from reoi.registry import SERVICES


def test_the_config_has_one_application_per_registry_service():
    config = load()
    check_against_registry(config)
    deployments = ray_config.deployments()
    assert list(deployments) == list(SERVICES)
    for name, dep in deployments.items():
        assert dep.route_prefix == route_prefix(name)
        options = dep.options
        assert {"num_cpus", "num_gpus"} <= set(options["ray_actor_options"])
        assert ("num_replicas" in options) != ("autoscaling_config" in options)
        if "autoscaling_config" in options:
            auto = options["autoscaling_config"]
            assert 1 <= auto["min_replicas"] <= auto["max_replicas"] and auto["target_ongoing_requests"] > 0
        assert dep.env_vars["REOI_SERVICE_TOKEN_FILE"]
    assert deployments["gateway"].env_vars["REOI_API_KEYS_FILE"]


@pytest.mark.parametrize("breakage, expected", [
    (lambda c: c["applications"].pop(), "registry's services"),
    (lambda c: c["applications"][1].update(route_prefix="/wm"), "route_prefix must be /world_model"),
    (lambda c: c["applications"][2].update(import_path="x:y"), "import_path"),
    (lambda c: c["applications"][1]["deployments"][0].update(num_replicas=2, autoscaling_config={}),
     "exclude each other"),
    (lambda c: c["applications"][0]["runtime_env"]["env_vars"].update(REOI_DEPTH_URL="http://127.0.0.1:8000/dep"),
     "REOI_DEPTH_URL"),
    (lambda c: c["applications"][4]["deployments"][0].pop("ray_actor_options"), "ray_actor_options"),
])
def test_a_config_that_does_not_fit_the_registry_is_refused(breakage, expected):
    config = copy.deepcopy(load())
    breakage(config)
    with pytest.raises(RayConfigError, match=expected):
        check_against_registry(config)


def test_the_config_is_a_valid_serve_config_and_its_builder_makes_each_deployment():
    pytest.importorskip("ray.serve", reason="the `ray` extra is not installed")
    from ray.serve.schema import ServeDeploySchema

    from reoi.ray_serve import build

    schema = ServeDeploySchema.model_validate(load()) if hasattr(ServeDeploySchema, "model_validate") \
        else ServeDeploySchema.parse_obj(load())
    assert [app.name for app in schema.applications] == list(SERVICES)
    for app in schema.applications:
        made = build(app.args)
        assert made._bound_deployment.name == app.name
    with pytest.raises(ValueError, match="args.service"):
        build({})
