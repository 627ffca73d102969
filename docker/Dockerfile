# The planning service (and the zenoh router, the same image with another command).
#   docker build -f docker/Dockerfile -t planner-service .
FROM python:3.11-slim

RUN apt-get update \
    && apt-get install -y --no-install-recommends libstdc++6 zlib1g \
    && rm -rf /var/lib/apt/lists/* \
    && useradd --create-home --uid 10001 planner

WORKDIR /app
COPY pyproject.toml README.md ./
COPY planner_service planner_service
COPY clients clients
COPY maps maps
RUN pip install --no-cache-dir . && rm -rf /root/.cache

USER planner
ENV PLANNER_MAPS=/app/maps PYTHONUNBUFFERED=1
EXPOSE 7447

# Healthy while this instance answers its own health key.
HEALTHCHECK --interval=15s --timeout=5s --start-period=20s --retries=3 \
    CMD planner-service query --connect "${PLANNER_CONNECT:-tcp/127.0.0.1:7447}" --timeout 3 \
        health --instance "$(cat /tmp/planner-instance)" || exit 1

ENTRYPOINT ["planner-service"]
CMD ["serve", "--listen", "tcp/0.0.0.0:7447", "--id-file", "/tmp/planner-instance"]
