# CPU only: the base as it is (reoi:light, and reoi:torch built with the CPU wheels of torch==2.13.0).
#   kubectl apply -k deploy/k8s/overlays/cpu
# Images from a registry (the tags light / torch stay):  images: [{name: reoi, newName: registry.example.com/reoi}]
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
resources:
  - ../../base
