# segmentation: OpenCV instance masks of the observation and of every predicted frame.
# Stateless: the HorizontalPodAutoscaler runs 2 or more replicas behind one Service, which the
# gateway reaches as http://segmentation:8002 (REOI_SEGMENTATION_URL).
apiVersion: apps/v1
kind: Deployment
metadata:
  name: segmentation
  labels:
    app.kubernetes.io/name: segmentation
    app.kubernetes.io/component: stage
spec:
  # no `replicas`: the HorizontalPodAutoscaler below owns the count
  selector:
    matchLabels:
      app.kubernetes.io/name: segmentation
  template:
    metadata:
      labels:
        app.kubernetes.io/name: segmentation
        app.kubernetes.io/component: stage
    spec:
      containers:
        - name: reoi
          image: reoi:light
          imagePullPolicy: IfNotPresent
          command: ["reoi", "serve", "segmentation"]
          ports:
            - name: http
              containerPort: 8002
          env:
            - name: REOI_PORT
              value: "8002"
            - name: REOI_SEGMENTATION_BACKEND
              value: "opencv"
          resources:
            requests: {cpu: "500m", memory: 256Mi}
            limits: {cpu: "1", memory: 1Gi}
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
  name: segmentation
  labels:
    app.kubernetes.io/name: segmentation
spec:
  selector:
    app.kubernetes.io/name: segmentation
  ports:
    - name: http
      port: 8002
      targetPort: http
---
apiVersion: autoscaling/v2
kind: HorizontalPodAutoscaler
metadata:
  name: segmentation
spec:
  scaleTargetRef:
    apiVersion: apps/v1
    kind: Deployment
    name: segmentation
  minReplicas: 2
  maxReplicas: 6
  metrics:
    - type: Resource
      resource:
        name: cpu
        target: {type: Utilization, averageUtilization: 70}
---
apiVersion: policy/v1
kind: PodDisruptionBudget
metadata:
  name: segmentation
spec:
  maxUnavailable: 1  # a drain evicts one replica at a time; the others keep answering
  selector:
    matchLabels:
      app.kubernetes.io/name: segmentation
