# gateway: the robot-facing API (/v1/select). It appends every answer to a hash-chained decision log,
# and one process writes a record folder (README "The decision log"), so it runs as ONE replica with
# the folder on a PersistentVolumeClaim, and `Recreate` so that a rollout never runs two writers.
# No HorizontalPodAutoscaler: the gateway only orchestrates (~150 MiB, little CPU); the model stages
# scale. The Service is ClusterIP: expose it to the robots' network with an overlay of your own
# (LoadBalancer, Ingress) or `kubectl -n reoi port-forward svc/gateway 8000`.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: gateway
  labels:
    app.kubernetes.io/name: gateway
    app.kubernetes.io/component: gateway
spec:
  replicas: 1
  strategy:
    type: Recreate
  selector:
    matchLabels:
      app.kubernetes.io/name: gateway
  template:
    metadata:
      labels:
        app.kubernetes.io/name: gateway
        app.kubernetes.io/component: gateway
    spec:
      containers:
        - name: reoi
          image: reoi:light
          imagePullPolicy: IfNotPresent
          command: ["reoi", "serve", "gateway"]
          ports:
            - name: http
              containerPort: 8000
          env:
            - name: REOI_PORT
              value: "8000"
            - name: REOI_API_KEYS_FILE
              value: /run/secrets/api_keys
            - name: REOI_RECORD_DIR
              value: /app/out/decisions
            - name: REOI_WORLD_MODEL_URL
              value: http://world-model:8001
            - name: REOI_SEGMENTATION_URL
              value: http://segmentation:8002
            - name: REOI_INPAINTING_URL
              value: http://inpainting:8003
            - name: REOI_DEPTH_URL
              value: http://depth:8004
            - name: REOI_VERIFIER_URL
              value: http://verifier:8005
          resources:
            requests: {cpu: 500m, memory: 256Mi}
            limits: {cpu: "1", memory: 1Gi}
          volumeMounts:
            - name: decisions
              mountPath: /app/out/decisions
      volumes:
        - name: secrets  # the robot keys (hashes) and the service token, at /run/secrets (pod-defaults.yaml)
          projected:
            defaultMode: 288  # 0440: the owner and the pod's group (fsGroup 10001)
            sources:
              - secret:
                  name: reoi-api-keys
                  items: [{key: api_keys, path: api_keys}]
              - secret:
                  name: reoi-service-token
                  items: [{key: service_token, path: service_token}]
        - name: decisions
          persistentVolumeClaim:
            claimName: decisions
---
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: decisions
  labels:
    app.kubernetes.io/name: gateway
spec:
  accessModes: [ReadWriteOnce]
  resources:
    requests:
      storage: 1Gi
---
apiVersion: v1
kind: Service
metadata:
  name: gateway
  labels:
    app.kubernetes.io/name: gateway
spec:
  selector:
    app.kubernetes.io/name: gateway
  ports:
    - name: http
      port: 8000
      targetPort: http
---
# One replica: `maxUnavailable: 1` lets a node drain evict it (robots get no answer, never an
# `execute`, until it is back on another node with the same volume) instead of blocking the drain.
apiVersion: policy/v1
kind: PodDisruptionBudget
metadata:
  name: gateway
spec:
  maxUnavailable: 1
  selector:
    matchLabels:
      app.kubernetes.io/name: gateway
