# oliviad with a named volume for its store and a tokens file as a secret.
#   printf 'admin ops %s\noperator alice %s\nrobot jackal-3 %s\n' \
#     olv_$(openssl rand -hex 20) olv_$(openssl rand -hex 20) olv_$(openssl rand -hex 20) > docker/tokens.txt
#   docker compose -f docker/compose.yaml up -d --build
# Optional teacher VLM (OpenAI-compatible chat completions):
#   OLIVIA_TEACHER_URL=https://vlm.example/v1/chat/completions OLIVIA_TEACHER_API_KEY=... docker compose ... up -d
name: olivia
services:
  oliviad:
    image: olivia:dev
    build:
      context: ..
      dockerfile: docker/Dockerfile
    ports:
      - "8080:8080"
    volumes:
      - olivia-data:/data
    secrets:
      - olivia_tokens            # mounted at /run/secrets/olivia_tokens, picked up by the entrypoint
    environment:
      OLIVIA_LISTEN: "0.0.0.0:8080"
      OLIVIA_DRAIN: "5"          # /readyz answers 503 for 5 s after SIGTERM, then the daemon stops
      OLIVIA_TEACHER_URL: "${OLIVIA_TEACHER_URL:-}"
      OLIVIA_TEACHER_MODEL: "${OLIVIA_TEACHER_MODEL:-gpt-4o}"
      OLIVIA_TEACHER_API_KEY: "${OLIVIA_TEACHER_API_KEY:-}"
    stop_grace_period: 30s
    restart: unless-stopped
    # Limits: the plan pipeline and llu_update jobs use what --threads allows; the
    # memory limit is the Kubernetes Deployment's (k8s/deployment.yaml, 6Gi).
    cpus: 2.0
    mem_limit: 6g
    # Rotated logs: at most 5 files of 10 MB (the daemon writes JSON lines to stderr).
    logging:
      driver: json-file
      options:
        max-size: "10m"
        max-file: "5"
    # The image's HEALTHCHECK (olivia-probe /readyz) applies.
secrets:
  olivia_tokens:
    file: ./tokens.txt
volumes:
  olivia-data:
