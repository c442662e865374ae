# world_model: rolls out the K plans of a request in one batch (torch image; REOI_TORCH_THREADS = the CPU limit).
# Stateless: the HorizontalPodAutoscaler runs 2 or more replicas behind one Service, which the
# gateway reaches as http://world-model:8001 (REOI_WORLD_MODEL_URL).
apiVersion: apps/v1
kind: Deployment
metadata:
  name: world-model
  labels:
    app.kubernetes.io/name: world-model
    app.kubernetes.io/component: stage
spec:
  # no `replicas`: the HorizontalPodAutoscaler below owns the count
  selector:
    matchLabels:
      app.kubernetes.io/name: world-model
  template:
    metadata:
      labels:
        app.kubernetes.io/name: world-model
        app.kubernetes.io/component: stage
    spec:
      containers:
        - name: reoi
          image: reoi:torch
          imagePullPolicy: IfNotPresent
          command: ["reoi", "serve", "world_model"]
          ports:
            - name: http
              containerPort: 8001
          env:
            - name: REOI_PORT
              value: "8001"
            - name: REOI_WORLD_MODEL_BACKEND
              value: "embedded"
            - name: REOI_WORLD_MODEL_CHECKPOINT
              value: "/app/checkpoints/world_model"
            - name: REOI_TORCH_THREADS
              value: "2"
          resources:
            requests: {cpu: "1", memory: 512Mi}
            limits: {cpu: "2", memory: 2Gi}
      volumes:
        - name: secrets  # the service token only (pod-defaults.yaml mounts it at /run/secrets)
          projected:
            defaultMode: 288  # 0440: the owner and the pod's group (fsGroup 10001)
            sources:
              - secret:
                  name: reoi-service-token
                  items: [{key: service_token, path: service_token}]
---
apiVersion: v1
kind: Service
metadata:
  name: world-model
  labels:
    app.kubernetes.io/name: world-model
spec:
  selector:
    app.kubernetes.io/name: world-model
  ports:
    - name: http
      port: 8001
      targetPort: http
---
apiVersion: autoscaling/v2
kind: HorizontalPodAutoscaler
metadata:
  name: world-model
spec:
  scaleTargetRef:
    apiVersion: apps/v1
    kind: Deployment
    name: world-model
  minReplicas: 2
  maxReplicas: 8
  metrics:
    - type: Resource
      resource:
        name: cpu
        target: {type: Utilization, averageUtilization: 70}
---
apiVersion: policy/v1
kind: PodDisruptionBudget
metadata:
  name: world-model
spec:
  maxUnavailable: 1  # a drain evicts one replica at a time; the others keep answering
  selector:
    matchLabels:
      app.kubernetes.io/name: world-model
