# The six processes of reoi/registry.py, one file each (Deployment, Service, PodDisruptionBudget, and a
# HorizontalPodAutoscaler for the model stages; the gateway instead has the decision log's volume).
# Render an overlay, not this base:  kubectl kustomize deploy/k8s/overlays/cpu
# Credentials are not generated here (no key is ever committed): create the two Secrets first, see
# README "Kubernetes".
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
namespace: reoi
labels:
  - pairs:
      app.kubernetes.io/part-of: reoi
resources:
  - namespace.yaml
  - gateway.yaml
  - world-model.yaml
  - segmentation.yaml
  - inpainting.yaml
  - depth.yaml
  - verifier.yaml
  - network-policy.yaml
patches:
  # what every pod shares: non-root security context, probes, writable /tmp, the service token's path
  - path: pod-defaults.yaml
    target:
      kind: Deployment
