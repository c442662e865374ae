# All six processes in containers. Healthchecks hit /readyz (503 until the backend is loaded);
# the gateway starts once every stage is ready. The world model runs as several replicas behind
# one name (Docker's DNS spreads connections); any stage can be scaled the same way:
#   docker compose up --scale segmentation=2
# GPU backends: uncomment a `deploy.resources.reservations.devices` block and select the backend
# and model folder through REOI_* settings (see docs/BACKENDS.md).
# Credentials (docker secrets, from files on the host): create them first and let the image's user read them:
#   reoi keys init && reoi keys add robot-1 && sudo chown 10001 out/secrets/*
# The gateway gets the robot keys (hashes) and the service token; each stage only the service token.
secrets:
  api_keys: {file: ./out/secrets/api_keys}
  service_token: {file: ./out/secrets/service_token}

x-stage-secrets: &stage-secrets
  REOI_SERVICE_TOKEN_FILE: /run/secrets/service_token
x-healthcheck: &readyz
  interval: 5s
  timeout: 3s
  retries: 60
  start_period: 10s

x-light: &light
  build: {context: ., dockerfile: docker/Dockerfile, target: light}
  image: reoi:light
  restart: unless-stopped

x-torch: &torch
  build: {context: ., dockerfile: docker/Dockerfile, target: torch}
  image: reoi:torch
  restart: unless-stopped

services:
  gateway:
    <<: *light
    command: ["reoi", "serve", "gateway"]
    ports: ["8000:8000"]
    secrets: [api_keys, service_token]
    environment:
      REOI_PORT: "8000"
      REOI_API_KEYS_FILE: /run/secrets/api_keys
      REOI_SERVICE_TOKEN_FILE: /run/secrets/service_token
      REOI_WORLD_MODEL_URL: http://world-model:8001
      REOI_SEGMENTATION_URL: http://segmentation:8002
      REOI_INPAINTING_URL: http://inpainting:8003
      REOI_DEPTH_URL: http://depth:8004
      REOI_VERIFIER_URL: http://verifier:8005
    volumes: ["./out/decisions:/app/out/decisions"]
    healthcheck:
      <<: *readyz
      test: ["CMD", "python", "-c", "import urllib.request; urllib.request.urlopen('http://127.0.0.1:8000/readyz')"]
    depends_on:
      world-model: {condition: service_healthy}
      segmentation: {condition: service_healthy}
      inpainting: {condition: service_healthy}
      depth: {condition: service_healthy}
      verifier: {condition: service_healthy}

  world-model:
    <<: *torch
    command: ["reoi", "serve", "world_model"]
    expose: ["8001"]
    secrets: [service_token]
    environment:
      <<: *stage-secrets
      REOI_PORT: "8001"
      REOI_WORLD_MODEL_BACKEND: embedded
      REOI_TORCH_THREADS: "2"
      # DINO-WM checkpoint instead (mount the training output folder; image with '.[dino_wm]',
      # docs/BACKENDS.md). Its pickles load only when the trust setting names that very folder:
      # REOI_WORLD_MODEL_BACKEND: dino_wm
      # REOI_WORLD_MODEL_CHECKPOINT: /models/dino_wm
      # REOI_WORLD_MODEL_TRUST_PICKLE: /models/dino_wm
      # REOI_WORLD_MODEL_DINO_WM_SRC: /models/dino_wm_src
      # REOI_WORLD_MODEL_DINOV2_PATH: /models/torch_hub
      # REOI_TORCH_DEVICE: cuda
    # volumes: ["/srv/models/dino_wm:/models/dino_wm:ro", "/srv/src/dino_wm:/models/dino_wm_src:ro",
    #           "/srv/models/torch_hub:/models/torch_hub:ro"]
    deploy:
      replicas: 2
      # resources:
      #   reservations:
      #     devices: [{driver: nvidia, count: 1, capabilities: [gpu]}]
    healthcheck:
      <<: *readyz
      test: ["CMD", "python", "-c", "import urllib.request; urllib.request.urlopen('http://127.0.0.1:8001/readyz')"]

  segmentation:
    <<: *light
    command: ["reoi", "serve", "segmentation"]
    expose: ["8002"]
    secrets: [service_token]
    environment:
      <<: *stage-secrets
      REOI_PORT: "8002"
      REOI_SEGMENTATION_BACKEND: opencv
      # Grounded-SAM2 instead (image: reoi:torch with '.[sam2]', docs/BACKENDS.md):
      # REOI_SEGMENTATION_BACKEND: sam2
      # REOI_SEGMENTATION_SAM2_CHECKPOINT: /models/sam2/sam2.1_hiera_large.pt
      # REOI_SEGMENTATION_SAM2_CONFIG: configs/sam2.1/sam2.1_hiera_l.yaml
      # REOI_SEGMENTATION_DETECTOR_PATH: /models/grounding-dino-base
      # REOI_TORCH_DEVICE: cuda
    # volumes: ["/srv/models/sam2:/models/sam2:ro", "/srv/models/grounding-dino-base:/models/grounding-dino-base:ro"]
    # deploy: {resources: {reservations: {devices: [{driver: nvidia, count: 1, capabilities: [gpu]}]}}}
    healthcheck:
      <<: *readyz
      test: ["CMD", "python", "-c", "import urllib.request; urllib.request.urlopen('http://127.0.0.1:8002/readyz')"]

  inpainting:
    <<: *light
    command: ["reoi", "serve", "inpainting"]
    expose: ["8003"]
    secrets: [service_token]
    environment:
      <<: *stage-secrets
      REOI_PORT: "8003"
      REOI_INPAINTING_BACKEND: opencv
      # LaMa (a TorchScript file) or a diffusers pipeline folder instead (image: reoi:torch with '.[inpaint]'):
      # REOI_INPAINTING_BACKEND: learned
      # REOI_INPAINTING_MODEL_PATH: /models/lama/big-lama.pt
      # REOI_TORCH_DEVICE: cuda
    # volumes: ["/srv/models/lama:/models/lama:ro"]
    # deploy: {resources: {reservations: {devices: [{driver: nvidia, count: 1, capabilities: [gpu]}]}}}
    healthcheck:
      <<: *readyz
      test: ["CMD", "python", "-c", "import urllib.request; urllib.request.urlopen('http://127.0.0.1:8003/readyz')"]

  depth:
    <<: *torch
    command: ["reoi", "serve", "depth"]
    expose: ["8004"]
    secrets: [service_token]
    environment:
      <<: *stage-secrets
      REOI_PORT: "8004"
      REOI_DEPTH_BACKEND: embedded
      # Depth Anything V2 instead (image with '.[depth_anything]'):
      # REOI_DEPTH_BACKEND: depth_anything
      # REOI_DEPTH_ANYTHING_PATH: /models/depth-anything-v2-small
      # REOI_TORCH_DEVICE: cuda
    # volumes: ["/srv/models/depth-anything-v2-small:/models/depth-anything-v2-small:ro"]
    # deploy: {resources: {reservations: {devices: [{driver: nvidia, count: 1, capabilities: [gpu]}]}}}
    healthcheck:
      <<: *readyz
      test: ["CMD", "python", "-c", "import urllib.request; urllib.request.urlopen('http://127.0.0.1:8004/readyz')"]

  verifier:
    <<: *light
    command: ["reoi", "serve", "verifier"]
    expose: ["8005"]
    secrets: [service_token]
    environment:
      <<: *stage-secrets
      REOI_PORT: "8005"
      REOI_VERIFIER_BACKEND: geometric
    healthcheck:
      <<: *readyz
      test: ["CMD", "python", "-c", "import urllib.request; urllib.request.urlopen('http://127.0.0.1:8005/readyz')"]
