# The planner calls no Kubernetes API: its service account carries no token.
apiVersion: v1
kind: ServiceAccount
metadata:
  name: intercept-planner
  namespace: intercept
  labels:
    app.kubernetes.io/name: intercept-planner
automountServiceAccountToken: false
