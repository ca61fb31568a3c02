# lubmon with everything around it: PostgreSQL, two lubmon replicas on the same database, Prometheus
# (scraping both with a metrics-scope key, evaluating the alert rules), Alertmanager with an example
# webhook receiver, and Grafana with the lubmon dashboard.
#
#   docker compose up -d --build       then: lubmon http://127.0.0.1:8001 and :8002, Grafana :3000,
#                                      Prometheus :9090, Alertmanager :9093 (all on 127.0.0.1 only)
#
# Secrets and passwords have defaults for a local try (deploy/secrets/README.md); set your own before
# anything else can reach the stack. docs/operations.md, "Deploying with Docker Compose", has the steps.
name: lubmon

x-lubmon: &lubmon
  build: .
  image: lubmon:local
  init: true
  restart: unless-stopped
  depends_on:
    postgres:
      condition: service_healthy
  # docker stop sends SIGTERM and, after the grace period, SIGKILL: longer than uvicorn's graceful
  # shutdown (timeout_graceful_shutdown in service/cli/serve.py, 10 s) and the workers' exit after it.
  stop_grace_period: 20s
  environment:
    # The password on its own, not inside the URL: lubmon sets it into the URL itself, so it may hold
    # any character ('@', '/', ':', '%') with no URL encoding, exactly as PostgreSQL gets it below.
    LUBMON_DATABASE_URL: postgresql+psycopg://lubmon@postgres:5432/lubmon
    LUBMON_DATABASE_PASSWORD: ${LUBMON_DB_PASSWORD:-lubmon-local-only}
    LUBMON_HOST: 0.0.0.0
    LUBMON_PORT: "8000"
    LUBMON_WORKERS: ${LUBMON_WORKERS:-2}
    # The two replicas share the host, and 'auto' sees only its own replica's workers: so no feature
    # processes unless asked for (lubmon's own default is auto; see docs/operations.md).
    LUBMON_FEATURE_PROCESSES: ${LUBMON_FEATURE_PROCESSES:-0}
    LUBMON_LOG_LEVEL: ${LUBMON_LOG_LEVEL:-info}
    # Each replica is its own container, so each has its own metrics directory, on its own tmpfs.
    PROMETHEUS_MULTIPROC_DIR: /tmp/lubmon-metrics
    LUBMON_API_KEY_FILES: >-
      prometheus:metrics:/run/secrets/lubmon_metrics_key
      operator:admin:/run/secrets/lubmon_admin_key
  secrets:
    - lubmon_metrics_key
    - lubmon_admin_key
  tmpfs:
    - /tmp
  # Each worker holds up to LUBMON_MAX_CONNECTIONS (1000) connections plus its own files; lubmon serve
  # raises the soft limit towards the hard one as far as it needs (docs/operations.md).
  ulimits:
    nofile: {soft: 4096, hard: 65536}
  healthcheck:
    test: ["CMD", "python", "/usr/local/lib/lubmon/healthcheck.py", "/readyz"]
    interval: 15s
    timeout: 5s
    retries: 3
    start_period: 60s

services:
  postgres:
    image: postgres:16
    restart: unless-stopped
    environment:
      POSTGRES_USER: lubmon
      POSTGRES_PASSWORD: ${LUBMON_DB_PASSWORD:-lubmon-local-only}
      POSTGRES_DB: lubmon
    volumes:
      - postgres-data:/var/lib/postgresql/data
    healthcheck:
      test: ["CMD-SHELL", "pg_isready -h 127.0.0.1 -U lubmon -d lubmon"]
      interval: 5s
      timeout: 5s
      retries: 12
      start_period: 10s

  lubmon-1:
    <<: *lubmon
    ports:
      - "127.0.0.1:8001:8000"

  lubmon-2:
    <<: *lubmon
    ports:
      - "127.0.0.1:8002:8000"

  prometheus:
    image: prom/prometheus:v2.53.2
    restart: unless-stopped
    command:
      - --config.file=/etc/prometheus/prometheus.yml
      - --storage.tsdb.path=/prometheus
      - --storage.tsdb.retention.time=${PROMETHEUS_RETENTION:-30d}
      - --web.enable-lifecycle
    volumes:
      - ./deploy/prometheus:/etc/prometheus:ro
      - prometheus-data:/prometheus
    secrets:
      - lubmon_metrics_key
    ports:
      - "127.0.0.1:9090:9090"
    depends_on:
      lubmon-1:
        condition: service_started
      lubmon-2:
        condition: service_started
      alertmanager:
        condition: service_started
    healthcheck:
      test: ["CMD", "wget", "-q", "-O", "/dev/null", "http://127.0.0.1:9090/-/ready"]
      interval: 15s
      timeout: 5s
      retries: 3

  alertmanager:
    image: prom/alertmanager:v0.27.0
    restart: unless-stopped
    command:
      - --config.file=/etc/alertmanager/alertmanager.yml
      - --storage.path=/alertmanager
    volumes:
      - ./deploy/alertmanager:/etc/alertmanager:ro
      - alertmanager-data:/alertmanager
    ports:
      - "127.0.0.1:9093:9093"
    depends_on:
      webhook:
        condition: service_started
    healthcheck:
      test: ["CMD", "wget", "-q", "-O", "/dev/null", "http://127.0.0.1:9093/-/ready"]
      interval: 15s
      timeout: 5s
      retries: 3

  # The example receiver: logs every alert Alertmanager sends (docker compose logs -f webhook).
  webhook:
    image: python:3.11-slim
    init: true
    restart: unless-stopped
    user: "65534:65534"
    command: ["python", "/app/receiver.py", "--host", "0.0.0.0", "--port", "8080"]
    volumes:
      - ./deploy/webhook:/app:ro
    healthcheck:
      test: ["CMD", "python", "-c", "import urllib.request; urllib.request.urlopen('http://127.0.0.1:8080/healthz', timeout=4)"]
      interval: 15s
      timeout: 5s
      retries: 3

  grafana:
    image: grafana/grafana:11.2.0
    restart: unless-stopped
    environment:
      GF_SECURITY_ADMIN_USER: admin
      GF_SECURITY_ADMIN_PASSWORD: ${GRAFANA_ADMIN_PASSWORD:-lubmon-local-only}
      GF_USERS_ALLOW_SIGN_UP: "false"
      GF_ANALYTICS_REPORTING_ENABLED: "false"
      GF_ANALYTICS_CHECK_FOR_UPDATES: "false"
      GF_DASHBOARDS_DEFAULT_HOME_DASHBOARD_PATH: /etc/grafana/dashboards/lubmon/lubmon.json
    volumes:
      - ./deploy/grafana/provisioning:/etc/grafana/provisioning:ro
      - ./deploy/grafana/dashboards:/etc/grafana/dashboards/lubmon:ro
      - grafana-data:/var/lib/grafana
    ports:
      - "127.0.0.1:3000:3000"
    depends_on:
      prometheus:
        condition: service_started
    healthcheck:
      test: ["CMD", "wget", "-q", "-O", "/dev/null", "http://127.0.0.1:3000/api/health"]
      interval: 15s
      timeout: 5s
      retries: 3

secrets:
  lubmon_metrics_key:
    file: ./deploy/secrets/lubmon_metrics_key
  lubmon_admin_key:
    file: ./deploy/secrets/lubmon_admin_key

volumes:
  postgres-data:
  prometheus-data:
  alertmanager-data:
  grafana-data:
