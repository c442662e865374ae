# One image definition for all six processes. Two final targets:
#   light  gateway, segmentation, inpainting, verifier (no torch)
#   torch  world_model, depth (adds torch, pinned exactly)
# The command selects the service:  reoi serve <name>
#
#   docker build -f docker/Dockerfile --target light -t reoi:light .
#   docker build -f docker/Dockerfile --target torch -t reoi:torch \
#       --build-arg TORCH_INDEX_URL=<your PyTorch CPU or CUDA wheel index> .
ARG PYTHON_IMAGE=python:3.11-slim

FROM ${PYTHON_IMAGE} AS base
ENV PYTHONDONTWRITEBYTECODE=1 PYTHONUNBUFFERED=1 PIP_NO_CACHE_DIR=1 PIP_DISABLE_PIP_VERSION_CHECK=1
RUN apt-get update && apt-get install -y --no-install-recommends libglib2.0-0 && rm -rf /var/lib/apt/lists/*
WORKDIR /app
COPY pyproject.toml README.md ./
COPY shared ./shared
COPY services ./services
COPY gateway ./gateway
COPY sim ./sim
COPY reoi ./reoi
COPY checkpoints ./checkpoints
COPY specs ./specs
RUN pip install .
ENV REOI_HOST=0.0.0.0
RUN useradd --create-home --uid 10001 reoi && mkdir -p /app/out && chown reoi /app/out
USER reoi

FROM base AS light
CMD ["reoi", "serve", "gateway"]

FROM base AS torch
USER root
# Empty TORCH_INDEX_URL installs torch==2.13.0 from the default index (a CUDA build on Linux).
ARG TORCH_INDEX_URL=
RUN if [ -n "$TORCH_INDEX_URL" ]; then pip install torch==2.13.0 --index-url "$TORCH_INDEX_URL"; \
    else pip install torch==2.13.0; fi
USER reoi
CMD ["reoi", "serve", "world_model"]
