# Only the gateway reaches the stages (beside the service token every stage route requires): nobody
# else in the cluster can ask the verifier for a verdict behind the gateway's back. Kubelet probes
# come from the node and are not affected. A Prometheus that scrapes the stages' /metrics needs a
# rule of its own here (and the service token, or REOI_OPEN_OPS_ENDPOINTS=true).
apiVersion: networking.k8s.io/v1
kind: NetworkPolicy
metadata:
  name: stages-from-gateway
spec:
  podSelector:
    matchLabels:
      app.kubernetes.io/component: stage
  policyTypes: [Ingress]
  ingress:
    - from:
        - podSelector:
            matchLabels:
              app.kubernetes.io/component: gateway
      ports:
        - port: http
