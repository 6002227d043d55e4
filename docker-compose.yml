# The swarm in containers: a Zenoh router, the world (realtime), one agent container per robot
# and the rerun dashboard (README, "Docker compose").
#
#   docker compose up                  # or docker-compose up (Debian's 1.29); SCENARIO=circle10 AGENTS=10 ...
#   docker compose run --rm agent      # one more agent: it asks world/join for a free robot
#   docker compose up --exit-code-from world world agent dashboard   # one run, then stop; name
#                                      # the services: the one-shot acl exiting would abort it
#
# Settings are environment variables (or a .env file beside this one), all optional:
#   SCENARIO             shipped scenario name (circle)
#   AGENTS               agent replicas, and the agents the world waits for before tick 0 (5,
#                        the robot count of circle; set it with SCENARIO)
#   ROUTER               the Zenoh router every client connects to (tcp/router:7447)
#   DASHBOARD_HOST       the host name a browser uses for this machine, in the printed URL (localhost)
#   DASHBOARD_WEB_PORT   web viewer port (9090)
#   DASHBOARD_GRPC_PORT  the viewer's gRPC data port (9877)
#   SWARM_IMAGE          the image built from docker/Dockerfile (safeswarm:latest)
#   SWARM_AGENT_IMAGE    the agents' slim image, its target `agent` (safeswarm-agent:latest)
# Access control is on: the one-shot service `acl` writes every process's credentials and the
# router's access control into the volume `acl` (/data/acl) before the others start; the router
# enforces them, each client logs in with its own (agents: the first free agent-K.json).
# Where eclipse/zenoh cannot be pulled, add `-f docker-compose.local.yml` (our image routes).
# tests/integration/test_compose.py starts these command lines as local processes, without Docker.
version: "3.8"

x-health: &health
  interval: 10s
  timeout: 5s
  retries: 3
  start_period: 30s

x-image: &image
  image: ${SWARM_IMAGE:-safeswarm:latest}
  build:
    context: .
    dockerfile: docker/Dockerfile
  init: true # docker-init as PID 1 forwards SIGTERM (Python as PID 1 would ignore it)
  environment:
    PYTHONUNBUFFERED: "1"

# The credentials exist before anyone uses them (compose 1.29 knows this condition).
x-after-acl: &after-acl
  acl:
    condition: service_completed_successfully

x-swarm: &swarm
  <<: *image
  depends_on:
    <<: *after-acl
    router:
      condition: service_started
  volumes:
    - acl:/data/acl:ro

services:
  acl:
    <<: *image
    # Every subject of the scenario's swarm (agent-K, world, dashboard, hw-K) gets a password and
    # exactly its keys; --keep: a second `up` keeps the passwords the running clients hold.
    command:
      - swarm
      - acl
      - ${SCENARIO:-circle}
      - --out
      - /data/acl
      - --listen
      - tcp/0.0.0.0:7447
      - --keep
    volumes:
      - acl:/data/acl
    restart: on-failure # a one-shot: done once it exited 0

  router:
    image: eclipse/zenoh:1.10.2 # the zenohd release of our pinned eclipse-zenoh==1.10.2
    init: true
    # router.json5 (access control, no multicast scouting) names its user dictionary
    # credentials.txt relative to itself; zenohd opens it from its working directory.
    command:
      - --config
      - /data/acl/router.json5
      - --listen
      - tcp/0.0.0.0:7447
      - --no-multicast-scouting
    working_dir: /data/acl
    volumes:
      - acl:/data/acl:ro
    depends_on: *after-acl
    ports:
      - "7447:7447" # agents on other machines connect here: --connect tcp/HOST:7447
    environment:
      RUST_LOG: info
    restart: unless-stopped
    healthcheck:
      <<: *health
      # the image has busybox, not curl: a socket listening on port 7447 (hex 1D17, state 0A)
      test: [CMD-SHELL, "grep -q ':1D17 00000000:0000 0A' /proc/net/tcp"]
      start_period: 10s

  world:
    <<: *swarm
    command:
      - swarm
      - world
      - ${SCENARIO:-circle}
      - --realtime
      - --wait-for
      - ${AGENTS:-5}
      - --connect
      - ${ROUTER:-tcp/router:7447}
      - --connect-timeout-ms
      - "30000"
      - --credentials
      - /data/acl/world.json
    volumes:
      - runs:/data/runs # run folders: /data/runs/<scenario>-world-<time>
      - acl:/data/acl:ro
    # A finished run exits 0 and stays down (`docker compose up world` runs it again); a crashed
    # world restarts and the running agents join it again.
    restart: on-failure
    healthcheck:
      <<: *health
      test: [CMD, swarm-healthcheck, --connected, "${ROUTER:-tcp/router:7447}"]

  agent:
    <<: *swarm
    # The slim image: the agent's dependencies only (no rerun, matplotlib or docs tooling).
    image: ${SWARM_AGENT_IMAGE:-safeswarm-agent:latest}
    build:
      context: .
      dockerfile: docker/Dockerfile
      target: agent
    command:
      - swarm
      - agent
      - --id
      - auto
      - --connect
      - ${ROUTER:-tcp/router:7447}
      - --connect-timeout-ms
      - "30000"
      - --credentials-dir # the first agent-K.json no other agent holds: robot K
      - /data/acl
    deploy:
      replicas: ${AGENTS:-5}
    # A crashed agent comes back and drives the robot it left (the free one). An agent refused
    # because every robot is driven (exit 4: every agent-K.json is held) also comes back, with Docker's growing delay: a
    # standby that takes over a robot whose agent is gone.
    restart: on-failure
    healthcheck:
      <<: *health
      test: [CMD, swarm-healthcheck, --connected, "${ROUTER:-tcp/router:7447}"]

  dashboard:
    <<: *swarm
    command:
      - swarm
      - dashboard
      - ${SCENARIO:-circle}
      - --connect
      - ${ROUTER:-tcp/router:7447}
      - --connect-timeout-ms
      - "30000"
      - --credentials
      - /data/acl/dashboard.json
      - --serve-web
      - --web-host
      - ${DASHBOARD_HOST:-localhost}
      - --web-port
      - ${DASHBOARD_WEB_PORT:-9090}
      - --grpc-port
      - ${DASHBOARD_GRPC_PORT:-9877}
    ports: # the same numbers inside and out: the browser is sent to the gRPC port by number
      - "${DASHBOARD_WEB_PORT:-9090}:${DASHBOARD_WEB_PORT:-9090}"
      - "${DASHBOARD_GRPC_PORT:-9877}:${DASHBOARD_GRPC_PORT:-9877}"
    restart: unless-stopped
    healthcheck:
      <<: *health
      test:
        - CMD
        - swarm-healthcheck
        - --connected
        - ${ROUTER:-tcp/router:7447}
        - --listening
        - ${DASHBOARD_WEB_PORT:-9090}
        - --listening
        - ${DASHBOARD_GRPC_PORT:-9877}

volumes:
  runs:
  acl: # credentials (mode 0600): docker compose run --rm --no-deps world cat /data/acl/agent-0.json
