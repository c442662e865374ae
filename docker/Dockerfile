# One image definition for all six processes. Two serving targets, and one for the simulator's tools:
#   light  gateway, segmentation, inpainting, verifier (no torch)
#   torch  world_model, depth (adds torch==2.13.0, its CPU or CUDA build chosen by TORCH_VARIANT)
#   bench  torch plus the simulator (sim/): reoi bench, reoi demo, reoi sim, reoi train (never served)
# The command selects the service:  reoi serve <name>. The serving images do not carry sim/: serving code
# never imports it (tests/spec/test_layering.py), and `reoi` offers the simulator's commands only where it is.
#
#   docker build -f docker/Dockerfile --target light -t reoi:light .
#   docker build -f docker/Dockerfile --target torch -t reoi:torch .                           # CPU wheels
#   docker build -f docker/Dockerfile --target torch -t reoi:torch-cuda --build-arg TORCH_VARIANT=cu128 .
#   docker build -f docker/Dockerfile --target bench -t reoi:bench .
#
# Every dependency comes from the hash-checked lock files in requirements/ (README: Reproducible
# installs); the project itself is installed last, without dependencies.
ARG PYTHON_IMAGE=python:3.11-slim

FROM ${PYTHON_IMAGE} AS base
ENV PYTHONDONTWRITEBYTECODE=1 PYTHONUNBUFFERED=1 PIP_NO_CACHE_DIR=1 PIP_DISABLE_PIP_VERSION_CHECK=1
RUN apt-get update && apt-get install -y --no-install-recommends libglib2.0-0 && rm -rf /var/lib/apt/lists/*
WORKDIR /app
COPY requirements/runtime.lock requirements/
RUN pip install --require-hashes -r requirements/runtime.lock
COPY pyproject.toml README.md ./
COPY shared ./shared
COPY services ./services
COPY gateway ./gateway
COPY reoi ./reoi
COPY checkpoints ./checkpoints
COPY specs ./specs
RUN pip install --no-deps -e .
ENV REOI_HOST=0.0.0.0
RUN useradd --create-home --uid 10001 reoi && mkdir -p /app/out && chown reoi /app/out
USER reoi

FROM base AS light
CMD ["reoi", "serve", "gateway"]

FROM base AS torch
USER root
# TORCH_VARIANT picks the wheels explicitly, never the default index's choice (a multi-GB CUDA build):
#   cpu (default)         torch==2.13.0+cpu and its dependencies, exactly as requirements/pytorch-cpu.lock pins and
#                         hashes them (tests/deploy checks the pin), from PyTorch's CPU wheel index
#   cu126, cu128, ...     torch==2.13.0 from PyTorch's wheel index for that CUDA version (pinned, not hash-checked:
#                         the lock holds the CPU build's hashes only)
# TORCH_INDEX is the root of PyTorch's wheel indexes (a mirror of it works the same).
ARG TORCH_VARIANT=cpu
ARG TORCH_INDEX=https://download.pytorch.org/whl
COPY requirements/pytorch-cpu.lock requirements/
RUN if [ "$TORCH_VARIANT" = cpu ]; then \
      pip install --require-hashes --extra-index-url "$TORCH_INDEX/cpu" -r requirements/pytorch-cpu.lock; \
    else \
      pip install --index-url "$TORCH_INDEX/$TORCH_VARIANT" torch==2.13.0; \
    fi
USER reoi
CMD ["reoi", "serve", "world_model"]

FROM torch AS bench
USER root
COPY sim ./sim
RUN pip install --no-deps -e .
USER reoi
CMD ["reoi", "bench", "--help"]
