"""The push embodiment's simulator: top-down planar pushing (specs/push.yaml; see sim/push/README.md)."""
