# verifier: distractor flags and plan verdicts (geometric backend).
# Stateless: the HorizontalPodAutoscaler runs 2 or more replicas behind one Service, which the
# gateway reaches as http://verifier:8005 (REOI_VERIFIER_URL).
apiVersion: apps/v1
kind: Deployment
metadata:
  name: verifier
  labels:
    app.kubernetes.io/name: verifier
    app.kubernetes.io/component: stage
spec:
  # no `replicas`: the HorizontalPodAutoscaler below owns the count
  selector:
    matchLabels:
      app.kubernetes.io/name: verifier
  template:
    metadata:
      labels:
        app.kubernetes.io/name: verifier
        app.kubernetes.io/component: stage
    spec:
      containers:
        - name: reoi
          image: reoi:light
          imagePullPolicy: IfNotPresent
          command: ["reoi", "serve", "verifier"]
          ports:
            - name: http
              containerPort: 8005
          env:
            - name: REOI_PORT
              value: "8005"
            - name: REOI_VERIFIER_BACKEND
              value: "geometric"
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
  name: verifier
  labels:
    app.kubernetes.io/name: verifier
spec:
  selector:
    app.kubernetes.io/name: verifier
  ports:
    - name: http
      port: 8005
      targetPort: http
---
apiVersion: autoscaling/v2
kind: HorizontalPodAutoscaler
metadata:
  name: verifier
spec:
  scaleTargetRef:
    apiVersion: apps/v1
    kind: Deployment
    name: verifier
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
  name: verifier
spec:
  maxUnavailable: 1  # a drain evicts one replica at a time; the others keep answering
  selector:
    matchLabels:
      app.kubernetes.io/name: verifier
