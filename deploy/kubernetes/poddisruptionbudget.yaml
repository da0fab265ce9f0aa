# A voluntary disruption (node drain, upgrade) takes at most one replica at a time.
apiVersion: policy/v1
kind: PodDisruptionBudget
metadata:
  name: intercept-planner
  namespace: intercept
  labels:
    app.kubernetes.io/name: intercept-planner
spec:
  maxUnavailable: 1
  selector:
    matchLabels:
      app.kubernetes.io/name: intercept-planner
