# The world model and depth on NVIDIA GPUs (one each per replica, through the NVIDIA device plugin's
# nvidia.com/gpu resource); the other four processes as in the CPU overlay.
#   docker build -f docker/Dockerfile --target torch -t reoi:torch-cuda \
#       --build-arg TORCH_INDEX_URL=<PyTorch's CUDA wheel index> .
#   kubectl apply -k deploy/k8s/overlays/gpu
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
resources:
  - ../../base
patches:
  - path: gpu-stage.yaml
    target: {kind: Deployment, name: world-model}
  - path: gpu-stage.yaml
    target: {kind: Deployment, name: depth}
  # a GPU per replica is scarce: start at one replica each; raise minReplicas where GPUs allow
  - path: gpu-autoscale.yaml
    target: {kind: HorizontalPodAutoscaler, name: world-model}
  - path: gpu-autoscale.yaml
    target: {kind: HorizontalPodAutoscaler, name: depth}
