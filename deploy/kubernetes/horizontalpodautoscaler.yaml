# Plans are CPU-bound (one solve per core at a time): scale on CPU, from 3 to 12 replicas.
# Scale-down is slow, as a replica's guidance streams move to another one when it goes.
apiVersion: autoscaling/v2
kind: HorizontalPodAutoscaler
metadata:
  name: intercept-planner
  namespace: intercept
  labels:
    app.kubernetes.io/name: intercept-planner
spec:
  scaleTargetRef:
    apiVersion: apps/v1
    kind: Deployment
    name: intercept-planner
  minReplicas: 3
  maxReplicas: 12
  metrics:
    - type: Resource
      resource:
        name: cpu
        target:
          type: Utilization
          averageUtilization: 70
  behavior:
    scaleDown:
      stabilizationWindowSeconds: 300
      policies:
        - type: Pods
          value: 1
          periodSeconds: 60
