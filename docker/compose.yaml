# Three replicas on a private network, each with its health check; ports published on loopback.
# Build the image first: bash docker/build.sh
services:
  planner-1: &planner
    image: intercept-planner:latest
    networks: [planners]
    ports: ["127.0.0.1:50061:50051", "127.0.0.1:9471:9464"]
    stop_signal: SIGTERM
    stop_grace_period: 15s
    healthcheck:
      test: ["CMD", "/intercept-planner", "healthcheck"]
      interval: 2s
      timeout: 2s
      retries: 3
  planner-2:
    <<: *planner
    ports: ["127.0.0.1:50062:50051", "127.0.0.1:9472:9464"]
  planner-3:
    <<: *planner
    ports: ["127.0.0.1:50063:50051", "127.0.0.1:9473:9464"]
networks:
  planners:
    internal: false
