# culdesac: the same build as the README's `cargo run --release -- serve`,
# in two stages: a Rust toolchain builds the binary, a distroless image runs it.
FROM rust:1.95-slim-bookworm AS build
WORKDIR /src
COPY Cargo.toml Cargo.lock ./
COPY src ./src
COPY migrations ./migrations
COPY data ./data
COPY openapi ./openapi
COPY ui ./ui
COPY benches ./benches
COPY tests ./tests
RUN cargo build --release --locked --bin culdesac \
    && mkdir -p /data

FROM gcr.io/distroless/cc-debian12:nonroot
COPY --from=build /src/target/release/culdesac /usr/local/bin/culdesac
COPY --from=build --chown=65532:65532 /data /data
# Listening beyond loopback needs an API key: create one on the volume first
# (docker run --rm -v culdesac-data:/data IMAGE keys create --name admin --scope admin).
ENV CULDESAC_LISTEN=0.0.0.0:8080 \
    CULDESAC_DATABASE=/data/culdesac.db
USER 65532:65532
VOLUME ["/data"]
EXPOSE 8080
HEALTHCHECK --interval=15s --timeout=3s --start-period=10s --retries=3 \
    CMD ["/usr/local/bin/culdesac", "healthcheck"]
ENTRYPOINT ["/usr/local/bin/culdesac"]
CMD ["serve"]
