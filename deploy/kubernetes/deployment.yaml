# Three stateless replicas. A plan depends only on its request and guidance only on the stream's
# setup and latest telemetry, so any replica serves any call and a stream resumes on another one.
#
# TLS and tokens come from two Secrets made outside this folder (README, "Running at scale"):
#   kubectl -n intercept create secret generic intercept-planner-tls \
#     --from-file=tls.crt --from-file=tls.key --from-file=ca.crt
#   kubectl -n intercept create secret generic intercept-planner-tokens --from-file=tokens
#
# Shutdown: the pod leaves the Service endpoints, the preStop sleep lets balancers and DNS see
# that, then SIGTERM starts the server's drain (health NOT_SERVING, GOAWAY, streams end with
# UNAVAILABLE, unary calls finish) of at most INTERCEPT_DRAIN_TIMEOUT_S. The grace period covers
# both with room to spare: 5 s + 10 s < 30 s.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: intercept-planner
  namespace: intercept
  labels:
    app.kubernetes.io/name: intercept-planner
    app.kubernetes.io/version: "0.1.0"
  annotations:
    # The one policy rule skipped (checked in CI by checkov): the image is built here and pushed
    # to the operator's registry, so its digest is known only at deploy time; pin it then.
    checkov.io/skip1: CKV_K8S_43=the image digest is known only after the operator's push
spec:
  replicas: 3
  revisionHistoryLimit: 5
  selector:
    matchLabels:
      app.kubernetes.io/name: intercept-planner
  strategy:
    type: RollingUpdate
    rollingUpdate:
      maxUnavailable: 0
      maxSurge: 1
  template:
    metadata:
      labels:
        app.kubernetes.io/name: intercept-planner
        app.kubernetes.io/version: "0.1.0"
      annotations:
        prometheus.io/scrape: "true"
        prometheus.io/port: "9464"
        prometheus.io/path: /metrics
    spec:
      serviceAccountName: intercept-planner
      automountServiceAccountToken: false
      terminationGracePeriodSeconds: 30
      securityContext:
        runAsNonRoot: true
        runAsUser: 65532
        runAsGroup: 65532
        # The Secret volumes' files belong to this group (mode 0440).
        fsGroup: 65532
        seccompProfile:
          type: RuntimeDefault
      topologySpreadConstraints:
        - maxSkew: 1
          topologyKey: kubernetes.io/hostname
          whenUnsatisfiable: ScheduleAnyway
          labelSelector:
            matchLabels:
              app.kubernetes.io/name: intercept-planner
      containers:
        - name: intercept-planner
          # Built by docker/build.sh (no base image) and pushed to the cluster's registry; pin
          # the digest the push printed in place of the tag.
          image: registry.example.internal/intercept-planner:0.1.0
          imagePullPolicy: Always
          args: ["serve"]
          env:
            - name: INTERCEPT_LISTEN
              value: "0.0.0.0:50051"
            - name: INTERCEPT_HEALTH_LISTEN
              value: "0.0.0.0:50052"
            - name: INTERCEPT_METRICS_LISTEN
              value: "0.0.0.0:9464"
            - name: INTERCEPT_LOG_FORMAT
              value: json
            - name: INTERCEPT_DRAIN_TIMEOUT_S
              value: "10"
            - name: INTERCEPT_TLS_CERT
              value: /etc/intercept/tls/tls.crt
            - name: INTERCEPT_TLS_KEY
              value: /etc/intercept/tls/tls.key
            - name: INTERCEPT_TLS_CLIENT_CA
              value: /etc/intercept/tls/ca.crt
            - name: INTERCEPT_AUTH_TOKENS_FILE
              value: /etc/intercept/tokens/tokens
          ports:
            - name: grpc
              containerPort: 50051
              protocol: TCP
            - name: health
              containerPort: 50052
              protocol: TCP
            - name: metrics
              containerPort: 9464
              protocol: TCP
          # The kubelet's gRPC probes speak plaintext and carry no token: they call
          # grpc.health.v1 on the plaintext health port, which serves nothing else.
          startupProbe:
            grpc:
              port: 50052
            periodSeconds: 1
            failureThreshold: 30
          readinessProbe:
            grpc:
              port: 50052
            periodSeconds: 2
            failureThreshold: 1
          livenessProbe:
            grpc:
              port: 50052
            periodSeconds: 10
            timeoutSeconds: 2
            failureThreshold: 3
          lifecycle:
            # No shell in the image: the kubelet sleeps (PodLifecycleSleepAction).
            preStop:
              sleep:
                seconds: 5
          resources:
            # Solves run one per core on a pool sized from the cores the container may use:
            # the limit is the replica's throughput (README, "Running at scale").
            requests:
              cpu: "1"
              memory: 256Mi
            limits:
              cpu: "2"
              memory: 1Gi
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            privileged: false
            capabilities:
              drop: ["ALL"]
          volumeMounts:
            - name: tls
              mountPath: /etc/intercept/tls
              readOnly: true
            - name: tokens
              mountPath: /etc/intercept/tokens
              readOnly: true
      volumes:
        - name: tls
          secret:
            secretName: intercept-planner-tls
            defaultMode: 0440
        - name: tokens
          secret:
            secretName: intercept-planner-tokens
            defaultMode: 0440
