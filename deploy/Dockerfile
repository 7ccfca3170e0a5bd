# One image for the router, the agent daemons, the orchestrator and `aicbba deploy init`.
#   docker build -f deploy/Dockerfile -t aicbba .        (from the repository root)
FROM python:3.11-slim

ENV PYTHONDONTWRITEBYTECODE=1 PYTHONUNBUFFERED=1 PIP_NO_CACHE_DIR=1
WORKDIR /app

# Runtime dependencies only: the base ones (numpy, scipy, msgpack, typer, rich, eclipse-zenoh)
# and the `deploy` extra (cryptography, for `deploy init`). No torch: only training imports it.
# gcc is there only while pip builds the selector's C kernel (setup.py), then removed.
COPY pyproject.toml setup.py README.md ./
COPY aicbba_daemon ./aicbba_daemon
COPY cli ./cli
RUN apt-get update && apt-get install -y --no-install-recommends gcc libc6-dev \
 && pip install ".[deploy]" \
 && python -c "import aicbba_daemon.algorithms._sga" \
 && apt-get purge -y --auto-remove gcc libc6-dev && rm -rf /var/lib/apt/lists/* \
 && useradd --create-home --uid 10001 aicbba

# Zenoh config samples (user/password, TLS) for `-c /app/deploy/zenoh/...`. Identities are not
# baked in: mount each container's own files at /identities (see docker-compose.yml).
COPY deploy/zenoh ./deploy/zenoh

USER aicbba
EXPOSE 7447
ENTRYPOINT ["aicbba"]
CMD ["--help"]
