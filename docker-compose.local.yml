# Override for machines that cannot pull eclipse/zenoh: our own image is the router, the
# embedded Zenoh router of `swarm run` (a Python session in router mode, multicast scouting
# off) on the same endpoint, enforcing the access control the `acl` service wrote, so nothing else
# changes.
#
#   docker compose -f docker-compose.yml -f docker-compose.local.yml up
#   docker-compose -f docker-compose.yml -f docker-compose.local.yml up   # Debian's 1.29
version: "3.8"

services:
  router:
    image: ${SWARM_IMAGE:-safeswarm:latest}
    build:
      context: .
      dockerfile: docker/Dockerfile
    command: [swarm, router, --acl, /data/acl, --listen, "tcp/0.0.0.0:7447"]
    healthcheck:
      test: [CMD, swarm-healthcheck, --listening, "7447"]
