# inpainting: cv2.inpaint of the observation minus the distractors.
# Stateless: the HorizontalPodAutoscaler runs 2 or more replicas behind one Service, which the
# gateway reaches as http://inpainting:8003 (REOI_INPAINTING_URL).
apiVersion: apps/v1
kind: Deployment
metadata:
  name: inpainting
  labels:
    app.kubernetes.io/name: inpainting
    app.kubernetes.io/component: stage
spec:
  # no `replicas`: the HorizontalPodAutoscaler below owns the count
  selector:
    matchLabels:
      app.kubernetes.io/name: inpainting
  template:
    metadata:
      labels:
        app.kubernetes.io/name: inpainting
        app.kubernetes.io/component: stage
    spec:
      containers:
        - name: reoi
          image: reoi:light
          imagePullPolicy: IfNotPresent
          command: ["reoi", "serve", "inpainting"]
          ports:
            - name: http
              containerPort: 8003
          env:
            - name: REOI_PORT
              value: "8003"
            - name: REOI_INPAINTING_BACKEND
              value: "opencv"
          resources:
            requests: {cpu: "250m", memory: 256Mi}
            limits: {cpu: "1", memory: 512Mi}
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
  name: inpainting
  labels:
    app.kubernetes.io/name: inpainting
spec:
  selector:
    app.kubernetes.io/name: inpainting
  ports:
    - name: http
      port: 8003
      targetPort: http
---
apiVersion: autoscaling/v2
kind: HorizontalPodAutoscaler
metadata:
  name: inpainting
spec:
  scaleTargetRef:
    apiVersion: apps/v1
    kind: Deployment
    name: inpainting
  minReplicas: 2
  maxReplicas: 4
  metrics:
    - type: Resource
      resource:
        name: cpu
        target: {type: Utilization, averageUtilization: 70}
---
apiVersion: policy/v1
kind: PodDisruptionBudget
metadata:
  name: inpainting
spec:
  maxUnavailable: 1  # a drain evicts one replica at a time; the others keep answering
  selector:
    matchLabels:
      app.kubernetes.io/name: inpainting
