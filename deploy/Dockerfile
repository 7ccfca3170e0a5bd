# One image for the router, the agent daemons and the orchestrator.
#   docker build -f deploy/Dockerfile -t aicbba .        (from the repository root)
FROM python:3.11-slim

ENV PYTHONDONTWRITEBYTECODE=1 PYTHONUNBUFFERED=1 PIP_NO_CACHE_DIR=1
WORKDIR /app

# The daemon needs only the base dependencies (numpy, scipy, msgpack, typer, rich, eclipse-zenoh):
# no torch, which only the training code imports.
COPY pyproject.toml README.md ./
COPY aicbba_daemon ./aicbba_daemon
COPY cli ./cli
RUN pip install . && useradd --create-home --uid 10001 aicbba

# Zenoh config samples (user/password, TLS) for `-c /app/deploy/zenoh/...`.
COPY deploy/zenoh ./deploy/zenoh

USER aicbba
EXPOSE 7447
ENTRYPOINT ["aicbba"]
CMD ["--help"]
