# One GPU per replica, the CUDA build of the torch image, torch on cuda.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: gpu-stage
spec:
  template:
    spec:
      tolerations:  # GPU node pools are usually tainted so that only GPU pods land there
        - key: nvidia.com/gpu
          operator: Exists
          effect: NoSchedule
      containers:
        - name: reoi
          image: reoi:torch-cuda
          env:
            - name: REOI_TORCH_DEVICE
              value: cuda
          resources:
            requests: {cpu: "1", memory: 2Gi}
            limits: {cpu: "2", memory: 6Gi, nvidia.com/gpu: 1}  # the CUDA context alone is ~0.5-1 GiB of host memory
