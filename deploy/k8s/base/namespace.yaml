# The restricted Pod Security Standard is enforced: every pod here must run as non-root, without
# privilege escalation, with all capabilities dropped and the runtime's seccomp profile.
apiVersion: v1
kind: Namespace
metadata:
  name: reoi
  labels:
    pod-security.kubernetes.io/enforce: restricted
    pod-security.kubernetes.io/warn: restricted
