apiVersion: autoscaling/v2
kind: HorizontalPodAutoscaler
metadata:
  name: gpu-stage
spec:
  minReplicas: 1
  maxReplicas: 4
