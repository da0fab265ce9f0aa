# In: the gRPC port from anywhere the cluster routes (clients, balancers), the metrics port, and
# the plaintext health port (the kubelet's probes). Out: nothing; the planner calls no one.
apiVersion: networking.k8s.io/v1
kind: NetworkPolicy
metadata:
  name: intercept-planner
  namespace: intercept
  labels:
    app.kubernetes.io/name: intercept-planner
spec:
  podSelector:
    matchLabels:
      app.kubernetes.io/name: intercept-planner
  policyTypes:
    - Ingress
    - Egress
  ingress:
    - ports:
        - protocol: TCP
          port: 50051
        - protocol: TCP
          port: 9464
        - protocol: TCP
          port: 50052
  egress: []
