# Patched into every Deployment of the base (the name below is replaced by each target's).
# Each pod runs one container named `reoi` with a port named `http`, which the probes use.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: every-deployment
spec:
  template:
    spec:
      automountServiceAccountToken: false  # no process talks to the Kubernetes API
      enableServiceLinks: false            # no <SERVICE>_PORT=tcp://... variables beside the REOI_ settings
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001   # the image's user (docker/Dockerfile: useradd --uid 10001 reoi)
        runAsGroup: 10001
        fsGroup: 10001     # the mounted secrets and the decision log's volume are readable by it
        seccompProfile:
          type: RuntimeDefault
      containers:
        - name: reoi
          env:
            - name: REOI_HOST
              value: 0.0.0.0
            - name: REOI_SERVICE_TOKEN_FILE
              value: /run/secrets/service_token
            - name: HOME  # the root filesystem is read-only: caches (torch, CUDA) go to the /tmp volume
              value: /tmp
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities:
              drop: [ALL]
          # /healthz answers as soon as uvicorn listens (the backend loads in a background thread);
          # /readyz is 503 until the backend is loaded or while credentials are missing (at the gateway,
          # also while its decision log cannot be written): the Service sends it nothing meanwhile.
          startupProbe:
            httpGet: {path: /healthz, port: http}
            periodSeconds: 2
            failureThreshold: 60
          livenessProbe:
            httpGet: {path: /healthz, port: http}
            periodSeconds: 10
            timeoutSeconds: 3
            failureThreshold: 3
          readinessProbe:
            httpGet: {path: /readyz, port: http}
            periodSeconds: 5
            timeoutSeconds: 3
            failureThreshold: 2
          lifecycle:  # stay up while the Service stops sending new connections here (scale-down, rollout)
            preStop:
              exec:
                command: [sleep, "5"]
          volumeMounts:
            - name: tmp
              mountPath: /tmp
            - name: secrets
              mountPath: /run/secrets
              readOnly: true
      volumes:
        - name: tmp
          emptyDir:
            sizeLimit: 256Mi
