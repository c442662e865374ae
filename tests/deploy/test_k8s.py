"""deploy/k8s: both overlays render with `kubectl kustomize`, pass the Kubernetes schemas
(`kubernetes-validate`, offline) and agree with the service registry, the Dockerfile and compose.yaml.

No cluster runs here: what is checked is the rendered YAML. Skips cleanly without kubectl (a Debian
package) or without kubernetes-validate (the `dev` extra).
"""

from __future__ import annotations

import copy
import re
import shutil
import subprocess
from pathlib import Path

import pytest
import yaml

from reoi.registry import SERVICES
from shared.settings import Settings

ROOT = Path(__file__).resolve().parents[2]
K8S = ROOT / "deploy" / "k8s"
OVERLAYS = ("cpu", "gpu")
TORCH_SERVICES = {"world_model", "depth"}  # torch image; the gpu overlay gives them a GPU each
STAGES = [name for name in SERVICES if name != "gateway"]
DOCKERFILE = (ROOT / "docker" / "Dockerfile").read_text()
COMPOSE = yaml.safe_load((ROOT / "compose.yaml").read_text())["services"]
# schema versions: an older release still widely run, and the newest the package bundles
SCHEMA_VERSIONS = ("1.29", "latest")


def k8s_name(name: str) -> str:
    """Registry name -> Kubernetes object and DNS name (no underscores allowed): world_model -> world-model."""
    return name.replace("_", "-")


def render(overlay: str) -> list[dict]:
    kubectl = shutil.which("kubectl")
    if kubectl is None:
        pytest.skip("kubectl is not installed (Debian package `kubectl`)")
    out = subprocess.run([kubectl, "kustomize", str(K8S / "overlays" / overlay)],
                         capture_output=True, text=True, timeout=120, check=False)
    assert out.returncode == 0, out.stderr
    return [doc for doc in yaml.safe_load_all(out.stdout) if doc]


@pytest.fixture(scope="module")
def rendered() -> dict[str, list[dict]]:
    return {overlay: render(overlay) for overlay in OVERLAYS}


def objects(docs: list[dict], kind: str) -> dict[str, dict]:
    return {doc["metadata"]["name"]: doc for doc in docs if doc["kind"] == kind}


def container(deployment: dict) -> dict:
    (only,) = deployment["spec"]["template"]["spec"]["containers"]
    return only


def env_of(deployment: dict) -> dict[str, str]:
    return {item["name"]: item["value"] for item in container(deployment)["env"]}


def quantity(text: str | int) -> float:
    """A Kubernetes quantity as a number: '500m' -> 0.5, '2Gi' -> 2*2**30, 2 -> 2."""
    match = re.fullmatch(r"(\d+(?:\.\d+)?)(m|Ki|Mi|Gi|Ti|k|M|G)?", str(text))
    assert match, f"not a quantity: {text!r}"
    scale = {None: 1, "m": 1e-3, "k": 1e3, "M": 1e6, "G": 1e9, "Ki": 2**10, "Mi": 2**20, "Gi": 2**30, "Ti": 2**40}
    return float(match.group(1)) * scale[match.group(2)]


def test_quantity_parser():
    assert quantity("500m") == 0.5 and quantity("2") == 2 and quantity("1Gi") == 2**30
    with pytest.raises(AssertionError):
        quantity("lots")


@pytest.mark.parametrize("overlay", OVERLAYS)
def test_a_deployment_and_a_service_per_registered_process(rendered, overlay):
    docs = rendered[overlay]
    expected = {k8s_name(name) for name in SERVICES}
    assert set(objects(docs, "Deployment")) == expected
    assert set(objects(docs, "Service")) == expected
    assert set(objects(docs, "PodDisruptionBudget")) == expected
    assert {doc["metadata"].get("namespace") for doc in docs if doc["kind"] != "Namespace"} == {"reoi"}
    assert not objects(docs, "Secret"), "keys are created with kubectl, never committed or generated from the repo"


@pytest.mark.parametrize("overlay", OVERLAYS)
@pytest.mark.parametrize("name", list(SERVICES))
def test_command_port_and_service_agree_with_the_registry(rendered, overlay, name):
    spec, docs = SERVICES[name], rendered[overlay]
    deployment, service = objects(docs, "Deployment")[k8s_name(name)], objects(docs, "Service")[k8s_name(name)]
    box = container(deployment)
    assert box["command"] == ["reoi", "serve", name]
    assert box["ports"] == [{"name": "http", "containerPort": spec.default_port}]
    env = env_of(deployment)
    assert env["REOI_PORT"] == str(spec.default_port) and env["REOI_HOST"] == "0.0.0.0"
    assert service["spec"]["ports"] == [{"name": "http", "port": spec.default_port, "targetPort": "http"}]
    pod_labels = deployment["spec"]["template"]["metadata"]["labels"]
    selector = deployment["spec"]["selector"]["matchLabels"]
    assert selector.items() <= pod_labels.items()
    assert service["spec"]["selector"] == selector, "the Service routes to this Deployment's pods"
    others = [d for n, d in objects(docs, "Deployment").items() if n != k8s_name(name)]
    assert not any(selector.items() <= d["spec"]["template"]["metadata"]["labels"].items() for d in others)
    # the same image split as compose: torch only where the backend needs it
    image = box["image"]
    assert image.startswith("reoi:torch" if name in TORCH_SERVICES else "reoi:light"), image
    assert COMPOSE[k8s_name(name)]["image"] in image


@pytest.mark.parametrize("overlay", OVERLAYS)
def test_every_env_name_is_a_setting(rendered, overlay):
    for deployment in objects(rendered[overlay], "Deployment").values():
        for key in env_of(deployment):
            if key == "HOME":
                continue
            assert key.startswith("REOI_") and key.removeprefix("REOI_").lower() in Settings.model_fields, key


@pytest.mark.parametrize("overlay", OVERLAYS)
def test_gateway_reaches_every_stage_by_its_service_name(rendered, overlay):
    env = env_of(objects(rendered[overlay], "Deployment")["gateway"])
    services = objects(rendered[overlay], "Service")
    for name in STAGES:
        spec = SERVICES[name]
        assert env[spec.url_env] == f"http://{k8s_name(name)}:{spec.default_port}"
        assert services[k8s_name(name)]["spec"]["ports"][0]["port"] == spec.default_port


@pytest.mark.parametrize("overlay", OVERLAYS)
def test_probes_on_healthz_and_readyz_a_prestop_pause_and_resources(rendered, overlay):
    for name, deployment in objects(rendered[overlay], "Deployment").items():
        box = container(deployment)
        for probe, path in (("startupProbe", "/healthz"), ("livenessProbe", "/healthz"), ("readinessProbe", "/readyz")):
            assert box[probe]["httpGet"] == {"path": path, "port": "http"}, (name, probe)
        assert box["lifecycle"]["preStop"]["exec"]["command"][0] == "sleep", "endpoints go before the process"
        grace = deployment["spec"]["template"]["spec"].get("terminationGracePeriodSeconds", 30)
        assert int(box["lifecycle"]["preStop"]["exec"]["command"][1]) < grace
        requests, limits = box["resources"]["requests"], box["resources"]["limits"]
        for resource in ("cpu", "memory"):
            assert 0 < quantity(requests[resource]) <= quantity(limits[resource]), (name, resource)


@pytest.mark.parametrize("overlay", OVERLAYS)
def test_pods_run_as_the_images_non_root_user_with_a_read_only_root(rendered, overlay):
    uid = int(re.search(r"useradd .*--uid (\d+)", DOCKERFILE).group(1))
    workdir = re.search(r"^WORKDIR (\S+)$", DOCKERFILE, re.M).group(1)
    for name, deployment in objects(rendered[overlay], "Deployment").items():
        pod = deployment["spec"]["template"]["spec"]
        assert pod["securityContext"]["runAsNonRoot"] is True
        assert pod["securityContext"]["runAsUser"] == uid == pod["securityContext"]["fsGroup"]
        assert pod["securityContext"]["seccompProfile"] == {"type": "RuntimeDefault"}
        assert pod["automountServiceAccountToken"] is False
        assert pod["enableServiceLinks"] is False, "no injected <SERVICE>_PORT variables beside REOI_*"
        box = container(deployment)
        context = box["securityContext"]
        assert context["allowPrivilegeEscalation"] is False and not context.get("privileged", False)
        assert context["readOnlyRootFilesystem"] is True
        assert context["capabilities"] == {"drop": ["ALL"]}
        # every path the process writes is a volume: /tmp, and the gateway's decision log
        volumes = {v["name"]: v for v in pod["volumes"]}
        mounts = {m["mountPath"]: m["name"] for m in box["volumeMounts"]}
        assert "emptyDir" in volumes[mounts["/tmp"]]
        env = env_of(deployment)
        if "REOI_RECORD_DIR" in env:
            assert "persistentVolumeClaim" in volumes[mounts[env["REOI_RECORD_DIR"]]]
        assert (name == "gateway") == ("REOI_RECORD_DIR" in env)
        # checkpoints are read from the image's copy of checkpoints/ (WORKDIR + COPY checkpoints)
        for key in ("REOI_WORLD_MODEL_CHECKPOINT", "REOI_DEPTH_CHECKPOINT"):
            if key in env:
                assert env[key].startswith(workdir + "/checkpoints/")
                assert (ROOT / Path(env[key]).relative_to(workdir) / "config.json").is_file(), env[key]
    namespace = objects(rendered[overlay], "Namespace")["reoi"]
    assert namespace["metadata"]["labels"]["pod-security.kubernetes.io/enforce"] == "restricted"


def _secret_files(deployment: dict) -> dict[str, str]:
    """Mounted secret files: path in the container -> 'secret-name/key'."""
    pod, box = deployment["spec"]["template"]["spec"], container(deployment)
    volumes = {v["name"]: v for v in pod["volumes"]}
    files = {}
    for mount in box["volumeMounts"]:
        volume = volumes[mount["name"]]
        sources = [s["secret"] for s in volume.get("projected", {}).get("sources", []) if "secret" in s]
        sources += [volume["secret"]] if "secret" in volume else []
        for secret in sources:
            assert mount.get("readOnly") is True
            for item in secret["items"]:
                files[f"{mount['mountPath']}/{item['path']}"] = f"{secret.get('name', secret.get('secretName'))}/{item['key']}"
    return files


@pytest.mark.parametrize("overlay", OVERLAYS)
def test_only_the_gateway_holds_robot_keys_and_every_process_the_service_token(rendered, overlay):
    for name, deployment in objects(rendered[overlay], "Deployment").items():
        files, env = _secret_files(deployment), env_of(deployment)
        expected = {env["REOI_SERVICE_TOKEN_FILE"]: "reoi-service-token/service_token"}
        if name == "gateway":
            expected[env["REOI_API_KEYS_FILE"]] = "reoi-api-keys/api_keys"
        else:
            assert "REOI_API_KEYS_FILE" not in env
        assert files == expected, name
        # the same paths inside the container as compose's docker secrets
        compose_env = COMPOSE[k8s_name(name)]["environment"]
        assert {k: v for k, v in env.items() if k.endswith("_FILE")} == {
            k: v for k, v in compose_env.items() if k.endswith("_FILE")}


@pytest.mark.parametrize("overlay", OVERLAYS)
def test_stages_autoscale_the_gateway_is_one_writer(rendered, overlay):
    docs = rendered[overlay]
    deployments, hpas, pdbs = (objects(docs, kind) for kind in
                               ("Deployment", "HorizontalPodAutoscaler", "PodDisruptionBudget"))
    assert set(hpas) == {k8s_name(name) for name in STAGES}
    for name, hpa in hpas.items():
        spec = hpa["spec"]
        assert spec["scaleTargetRef"] == {"apiVersion": "apps/v1", "kind": "Deployment", "name": name}
        assert 1 <= spec["minReplicas"] <= spec["maxReplicas"]
        assert "replicas" not in deployments[name]["spec"], "the autoscaler owns the replica count"
        assert spec["metrics"][0]["resource"]["name"] == "cpu"
    gateway = deployments["gateway"]["spec"]
    assert gateway["replicas"] == 1 and gateway["strategy"] == {"type": "Recreate"}, "never two log writers"
    claim = objects(docs, "PersistentVolumeClaim")["decisions"]
    assert claim["spec"]["accessModes"] == ["ReadWriteOnce"]
    for name, pdb in pdbs.items():
        assert pdb["spec"]["selector"] == deployments[name]["spec"]["selector"]
        assert pdb["spec"]["maxUnavailable"] == 1, "drains proceed one pod at a time"


@pytest.mark.parametrize("overlay", OVERLAYS)
def test_only_the_gateway_may_connect_to_the_stages(rendered, overlay):
    (policy,) = objects(rendered[overlay], "NetworkPolicy").values()
    spec = policy["spec"]

    def selects(selector: dict, deployment: dict) -> bool:
        return selector["matchLabels"].items() <= deployment["spec"]["template"]["metadata"]["labels"].items()

    (rule,) = spec["ingress"]
    (source,) = rule["from"]
    assert spec["policyTypes"] == ["Ingress"] and rule["ports"] == [{"port": "http"}]
    for name, deployment in objects(rendered[overlay], "Deployment").items():
        is_gateway = name == "gateway"
        assert selects(spec["podSelector"], deployment) is not is_gateway, name
        assert selects(source["podSelector"], deployment) is is_gateway, name


def test_gpu_overlay_gives_the_torch_stages_a_gpu_and_changes_nothing_else(rendered):
    cpu, gpu = (objects(rendered[o], "Deployment") for o in OVERLAYS)
    for name in SERVICES:
        key = k8s_name(name)
        if name not in TORCH_SERVICES:
            assert gpu[key] == cpu[key], name
            continue
        box, env = container(gpu[key]), env_of(gpu[key])
        assert box["resources"]["limits"]["nvidia.com/gpu"] == 1
        assert "nvidia.com/gpu" not in container(cpu[key])["resources"]["limits"]
        assert env["REOI_TORCH_DEVICE"] == "cuda" and "REOI_TORCH_DEVICE" not in env_of(cpu[key])
        assert "cuda" in box["image"].split(":")[1] and "cuda" not in container(cpu[key])["image"]
        # everything else (command, probes, security, secrets) is the base's
        same = copy.deepcopy(gpu[key])
        same_box = container(same)
        same_box.update(image=container(cpu[key])["image"], resources=container(cpu[key])["resources"])
        same_box["env"] = [e for e in same_box["env"] if e["name"] != "REOI_TORCH_DEVICE"]
        same["spec"]["template"]["spec"].pop("tolerations")
        assert same == cpu[key]


@pytest.mark.parametrize("version", SCHEMA_VERSIONS)
@pytest.mark.parametrize("overlay", OVERLAYS)
def test_overlay_passes_the_kubernetes_schemas(rendered, overlay, version):
    kv = pytest.importorskip("kubernetes_validate")
    version = kv.latest_version() if version == "latest" else version
    for doc in rendered[overlay]:
        kv.validate(doc, version, strict=True)  # raises naming the field


def test_the_schema_check_can_fail(rendered):
    kv = pytest.importorskip("kubernetes_validate")
    broken = copy.deepcopy(objects(rendered["cpu"], "Deployment")["gateway"])
    container(broken)["readinesProbe"] = container(broken).pop("readinessProbe")  # a typo
    with pytest.raises(kv.ValidationError):
        kv.validate(broken, "1.29", strict=True)
