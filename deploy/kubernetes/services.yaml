# Two Services over the same pods:
# - `intercept-planner-headless` (no cluster IP): DNS returns every ready pod's address, for
#   client-side round-robin (gRPC's `dns:///intercept-planner-headless.intercept:50051` with the
#   round_robin policy). One HTTP/2 connection carries many calls, so a cluster IP (one TCP
#   connection, one pod) would not spread a client's calls.
# - `intercept-planner`: a ClusterIP for clients that balance at L7 in front (nginx grpc_pass, an
#   ingress, a mesh) and for the metrics scrape.
apiVersion: v1
kind: Service
metadata:
  name: intercept-planner-headless
  namespace: intercept
  labels:
    app.kubernetes.io/name: intercept-planner
spec:
  clusterIP: None
  selector:
    app.kubernetes.io/name: intercept-planner
  ports:
    - name: grpc
      port: 50051
      targetPort: grpc
      appProtocol: grpc
---
apiVersion: v1
kind: Service
metadata:
  name: intercept-planner
  namespace: intercept
  labels:
    app.kubernetes.io/name: intercept-planner
spec:
  type: ClusterIP
  selector:
    app.kubernetes.io/name: intercept-planner
  ports:
    - name: grpc
      port: 50051
      targetPort: grpc
      appProtocol: grpc
    - name: metrics
      port: 9464
      targetPort: metrics
      appProtocol: http
