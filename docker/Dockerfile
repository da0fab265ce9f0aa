# The intercept-planner image: one statically linked binary in an empty image.
#
# No base image is pulled: `docker/build.sh` builds the binary on the host
# (-C target-feature=+crt-static on the gnu target) into docker/context/, and this file only
# copies it. With a registry at hand, the same image builds in one step from the repository root
# with a Rust builder stage, e.g.
#   FROM rust:1.88 AS build
#   WORKDIR /src
#   COPY . .
#   RUN RUSTFLAGS="-C target-feature=+crt-static" cargo build --profile container \
#         --target x86_64-unknown-linux-gnu --bin intercept-planner
#   FROM scratch
#   COPY --from=build /src/target/x86_64-unknown-linux-gnu/container/intercept-planner /intercept-planner
# followed by the lines below from USER on.
FROM scratch
COPY intercept-planner /intercept-planner
USER 65532:65532
EXPOSE 50051 9464
ENV INTERCEPT_LISTEN=0.0.0.0:50051 \
    INTERCEPT_METRICS_LISTEN=0.0.0.0:9464 \
    INTERCEPT_LOG_FORMAT=json \
    INTERCEPT_HEALTHCHECK_ADDR=http://127.0.0.1:50051
# No shell in the image: the binary checks itself over grpc.health.v1.
HEALTHCHECK --interval=2s --timeout=2s --start-period=1s --retries=3 CMD ["/intercept-planner", "healthcheck"]
STOPSIGNAL SIGTERM
ENTRYPOINT ["/intercept-planner"]
CMD ["serve"]
