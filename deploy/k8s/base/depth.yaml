# depth: the U-Net's depth of the observation and of every predicted frame (torch image).
# Stateless: the HorizontalPodAutoscaler runs 2 or more replicas behind one Service, which the
# gateway reaches as http://depth:8004 (REOI_DEPTH_URL).
apiVersion: apps/v1
kind: Deployment
metadata:
  name: depth
  labels:
    app.kubernetes.io/name: depth
    app.kubernetes.io/component: stage
spec:
  # no `replicas`: the HorizontalPodAutoscaler below owns the count
  selector:
    matchLabels:
      app.kubernetes.io/name: depth
  template:
    metadata:
      labels:
        app.kubernetes.io/name: depth
        app.kubernetes.io/component: stage
    spec:
      containers:
        - name: reoi
          image: reoi:torch
          imagePullPolicy: IfNotPresent
          command: ["reoi", "serve", "depth"]
          ports:
            - name: http
              containerPort: 8004
          env:
            - name: REOI_PORT
              value: "8004"
            - name: REOI_DEPTH_BACKEND
              value: "embedded"
            - name: REOI_DEPTH_CHECKPOINT
              value: "/app/checkpoints/depth"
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
  name: depth
  labels:
    app.kubernetes.io/name: depth
spec:
  selector:
    app.kubernetes.io/name: depth
  ports:
    - name: http
      port: 8004
      targetPort: http
---
apiVersion: autoscaling/v2
kind: HorizontalPodAutoscaler
metadata:
  name: depth
spec:
  scaleTargetRef:
    apiVersion: apps/v1
    kind: Deployment
    name: depth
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
  name: depth
spec:
  maxUnavailable: 1  # a drain evicts one replica at a time; the others keep answering
  selector:
    matchLabels:
      app.kubernetes.io/name: depth
