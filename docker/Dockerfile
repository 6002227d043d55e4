# One image for every safeswarm process: world, agent, dashboard and, in
# docker-compose.local.yml, the router. Its commands start with `swarm` (docker-compose.yml):
#   docker build -f docker/Dockerfile -t safeswarm .
#   docker run --rm --init safeswarm swarm agent --connect tcp/HOST:7447 --id auto
#
# BASE is any Debian-like image with python3 (3.11 or newer) and its venv module: the slim Python
# image by default, or one built locally where no image can be pulled (README, "Docker compose").
# The classic builder and BuildKit both build this file (docker-compose 1.29 uses the former).
ARG BASE=python:3.11-slim-bookworm

# --- build: a virtualenv with the project and its extras dashboards and ros -----------------
# (ros is rosbags, pure Python: `swarm hw` with the rmw_zenoh backend, and the `swarm` CLI
# imports it to build its parser.)
FROM ${BASE} AS build
# Optional, for a network whose TLS is inspected: put its CA bundle in docker/certs/ and build
# with --build-arg PIP_CERT=docker/certs/NAME.crt (pip reads PIP_CERT from the environment). The
# file stays in this stage; the final image has neither it nor this argument.
ARG PIP_CERT
ENV PIP_DISABLE_PIP_VERSION_CHECK=1 \
    PIP_NO_CACHE_DIR=1 \
    PIP_DEFAULT_TIMEOUT=180
WORKDIR /src
RUN python3 -m venv /opt/venv
COPY docker/certs/ docker/certs/
COPY pyproject.toml ./
# The dependencies first, read from pyproject.toml: a layer that source edits leave cached.
RUN /opt/venv/bin/python -c "import tomllib; p = tomllib.load(open('pyproject.toml', 'rb'))['project']; print('\n'.join(p['dependencies'] + p['optional-dependencies']['dashboards'] + p['optional-dependencies']['ros']))" > requirements.txt \
 && /opt/venv/bin/pip install -r requirements.txt
COPY . .
# The project as a regular (non-editable) install; the shipped scenarios come with it
# (<venv>/share/safeswarm/scenarios, pyproject.toml's data-files), checked here.
RUN /opt/venv/bin/pip install --no-deps '.[dashboards,ros]' \
 && /opt/venv/bin/swarm scenarios | grep -q circle

# --- run: the same base, the virtualenv, a non-root user; no compiler, no source tree --------
FROM ${BASE}
ENV PATH=/opt/venv/bin:$PATH \
    PYTHONUNBUFFERED=1 \
    MPLBACKEND=Agg \
    NUMBA_CACHE_DIR=/tmp/numba-cache
# /data/acl: the compose volume of credentials takes its owner and mode (0700) from here.
RUN useradd --create-home --uid 1000 --shell /bin/sh swarm \
 && mkdir -p /data/runs /data/acl \
 && chown -R swarm:swarm /data \
 && chmod 0700 /data/acl
COPY --from=build /opt/venv /opt/venv
COPY docker/healthcheck.py /usr/local/bin/swarm-healthcheck
RUN chmod 0755 /usr/local/bin/swarm-healthcheck
USER swarm
# Run folders go to /data/runs, credentials to /data/acl (named volumes in docker-compose.yml).
WORKDIR /data
# 7447: Zenoh (router); 9090, 9877: the dashboard's web viewer and its gRPC stream.
EXPOSE 7447 9090 9877
CMD ["swarm", "--help"]
