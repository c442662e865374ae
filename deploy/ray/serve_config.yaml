# Ray Serve config of the six processes, for `serve deploy deploy/ray/serve_config.yaml` on a real Ray
# cluster (with the repo installed on every node: `pip install torch==2.13.0 '.[ray]'`), and the per-service
# replicas / autoscaling / ray_actor_options that `reoi ray up` (a local multi-node cluster) deploys.
#
# Every service is one Serve application whose one deployment wraps the service's own FastAPI app
# factory (reoi/registry.py) with `serve.ingress` (reoi/ray_serve.py). The gateway is mounted at "/",
# each stage at "/<stage>" on the same Serve proxy, and the gateway reaches the stages through the
# proxy of its own node (proxy_location EveryNode: 127.0.0.1:8000/<stage>), with its HttpStages,
# exactly as it reaches separate processes.
#
# Credentials: every node needs the files at /run/secrets (as in deploy/k8s): `api_keys` (robot key
# hashes, the gateway only) and `service_token` (every stage and the gateway); `reoi keys init` makes them.
# On a GPU node: num_gpus: 1 for world_model and depth, and REOI_TORCH_DEVICE=cuda in their env_vars.
#
# `reoi ray up` reads `applications` (deployments, runtime_env) from this file and overrides the rest:
# proxy on the head node only, on 127.0.0.1 at the gateway's port, the stage URLs and credentials its own.
proxy_location: EveryNode
http_options:
  host: 0.0.0.0   # robots reach the gateway from outside; the stage routes need the service token
  port: 8000
applications:
  - name: gateway
    route_prefix: /
    import_path: reoi.ray_serve:build
    args: {service: gateway}
    runtime_env:
      env_vars:
        REOI_API_KEYS_FILE: /run/secrets/api_keys
        REOI_SERVICE_TOKEN_FILE: /run/secrets/service_token
        REOI_WORLD_MODEL_URL: http://127.0.0.1:8000/world_model
        REOI_SEGMENTATION_URL: http://127.0.0.1:8000/segmentation
        REOI_INPAINTING_URL: http://127.0.0.1:8000/inpainting
        REOI_DEPTH_URL: http://127.0.0.1:8000/depth
        REOI_VERIFIER_URL: http://127.0.0.1:8000/verifier
    deployments:
      - name: gateway
        autoscaling_config: {min_replicas: 1, max_replicas: 4, target_ongoing_requests: 2}
        ray_actor_options: {num_cpus: 0.5, num_gpus: 0}
  - name: world_model
    route_prefix: /world_model
    import_path: reoi.ray_serve:build
    args: {service: world_model}
    runtime_env:
      env_vars: {REOI_SERVICE_TOKEN_FILE: /run/secrets/service_token}
    deployments:
      - name: world_model
        autoscaling_config: {min_replicas: 1, max_replicas: 4, target_ongoing_requests: 2}
        ray_actor_options: {num_cpus: 1, num_gpus: 0}
  - name: segmentation
    route_prefix: /segmentation
    import_path: reoi.ray_serve:build
    args: {service: segmentation}
    runtime_env:
      env_vars: {REOI_SERVICE_TOKEN_FILE: /run/secrets/service_token}
    deployments:
      - name: segmentation
        autoscaling_config: {min_replicas: 1, max_replicas: 4, target_ongoing_requests: 2}
        ray_actor_options: {num_cpus: 0.5, num_gpus: 0}
  - name: inpainting
    route_prefix: /inpainting
    import_path: reoi.ray_serve:build
    args: {service: inpainting}
    runtime_env:
      env_vars: {REOI_SERVICE_TOKEN_FILE: /run/secrets/service_token}
    deployments:
      - name: inpainting
        num_replicas: 1
        ray_actor_options: {num_cpus: 0.5, num_gpus: 0}
  - name: depth
    route_prefix: /depth
    import_path: reoi.ray_serve:build
    args: {service: depth}
    runtime_env:
      env_vars: {REOI_SERVICE_TOKEN_FILE: /run/secrets/service_token}
    deployments:
      - name: depth
        autoscaling_config: {min_replicas: 1, max_replicas: 4, target_ongoing_requests: 2}
        ray_actor_options: {num_cpus: 1, num_gpus: 0}
  - name: verifier
    route_prefix: /verifier
    import_path: reoi.ray_serve:build
    args: {service: verifier}
    runtime_env:
      env_vars: {REOI_SERVICE_TOKEN_FILE: /run/secrets/service_token}
    deployments:
      - name: verifier
        num_replicas: 1
        ray_actor_options: {num_cpus: 0.5, num_gpus: 0}
