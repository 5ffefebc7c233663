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
# Root in the container: a secure fleet's identities are mounted as they were written,
# 0600 and owned by whoever ran `coordinator secrets`, and only root reads them then.
RUN mkdir -p /runs /records
CMD ["coordinator", "--help"]
