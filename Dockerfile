# Both binaries in one slim image: build the workspace once, ship coordinator and agent.
#   docker build -t shoal:latest .
# (docker-compose.yml, made by `coordinator compose`, builds it as well.)
FROM rust:1.95-slim-bookworm AS build
WORKDIR /src
COPY . .
RUN cargo build --release --locked -p coordinator -p agent \
 && strip target/release/coordinator target/release/agent

FROM debian:bookworm-slim
COPY --from=build /src/target/release/coordinator /src/target/release/agent /usr/local/bin/
COPY configs /shoal/configs
WORKDIR /shoal
# Unprivileged; the volumes of the compose file are written by this user.
RUN useradd --system --uid 10001 shoal && mkdir -p /runs /records && chown shoal /runs /records
USER shoal
CMD ["coordinator", "--help"]
