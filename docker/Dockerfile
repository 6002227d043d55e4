# The image of every safeswarm process: world, dashboard, agent and, in docker-compose.local.yml,
# the router; and a slim one for agents only (`--target agent`, what docker-compose.yml's agents
# run). Their commands start with `swarm` (docker-compose.yml):
#   docker build -f docker/Dockerfile -t safeswarm .
#   docker build -f docker/Dockerfile --target agent -t safeswarm-agent .
#   docker run --rm --init safeswarm swarm agent --connect tcp/HOST:7447 --id auto
#
# BASE is any Debian-like image with python3 (3.11 or newer) and its venv module: the slim Python
# image by default, or one built locally where no image can be pulled (README, "Docker compose").
# The classic builder and BuildKit both build this file (docker-compose 1.29 uses the former).
ARG BASE=python:3.11-slim-bookworm

# --- the virtualenvs: the agent's (the core dependencies it imports: no matplotlib, rerun or
# docs tooling), and the full one on top of it (+ matplotlib and the extras dashboards and ros;
# ros is rosbags, pure Python: `swarm hw` with the rmw_zenoh backend). Dependencies first, read
# from pyproject.toml: layers that source edits leave cached.
FROM ${BASE} AS deps-agent
# Optional, for a network whose TLS is inspected: put its CA bundle in docker/certs/ and build
# with --build-arg PIP_CERT=docker/certs/NAME.crt (pip reads PIP_CERT from the environment). The
# file stays in the build stages; the final images have neither it nor this argument (each
# stage that runs pip declares it: an ARG does not carry over from one stage to the next).
ARG PIP_CERT
ENV PIP_DISABLE_PIP_VERSION_CHECK=1 \
    PIP_NO_CACHE_DIR=1 \
    PIP_DEFAULT_TIMEOUT=180
WORKDIR /src
RUN python3 -m venv /opt/venv
COPY docker/certs/ docker/certs/
COPY pyproject.toml ./
# Only dashboards import matplotlib (plots, animations): the agent image leaves it out.
RUN /opt/venv/bin/python -c "import tomllib; p = tomllib.load(open('pyproject.toml', 'rb'))['project']; print('\n'.join(d for d in p['dependencies'] if not d.startswith('matplotlib')))" > requirements-agent.txt \
 && /opt/venv/bin/pip install -r requirements-agent.txt

FROM deps-agent AS deps
ARG PIP_CERT
RUN /opt/venv/bin/python -c "import tomllib; p = tomllib.load(open('pyproject.toml', 'rb'))['project']; print('\n'.join(p['dependencies'] + p['optional-dependencies']['dashboards'] + p['optional-dependencies']['ros']))" > requirements.txt \
 && /opt/venv/bin/pip install -r requirements.txt

# The project as a regular (non-editable) install; the shipped scenarios come with it
# (<venv>/share/safeswarm/scenarios, pyproject.toml's data-files), checked here.
FROM deps-agent AS build-agent
ARG PIP_CERT
COPY . .
RUN /opt/venv/bin/pip install --no-deps . \
 && /opt/venv/bin/python -c "from swarm.scenario import load_scenario; load_scenario('circle')" \
 && /opt/venv/bin/swarm agent --help > /dev/null \
 && ! /opt/venv/bin/python -c "import matplotlib" 2> /dev/null

FROM deps AS build
ARG PIP_CERT
COPY . .
RUN /opt/venv/bin/pip install --no-deps '.[dashboards,ros]' \
 && /opt/venv/bin/swarm scenarios | grep -q circle

# --- run: the same base, a virtualenv, a non-root user; no compiler, no source tree --------
FROM ${BASE} AS run
ENV PATH=/opt/venv/bin:$PATH \
    PYTHONUNBUFFERED=1 \
    MPLBACKEND=Agg \
    NUMBA_CACHE_DIR=/tmp/numba-cache
# /data/acl: the compose volume of credentials takes its owner and mode (0700) from here.
RUN useradd --create-home --uid 1000 --shell /bin/sh swarm \
 && mkdir -p /data/runs /data/acl \
 && chown -R swarm:swarm /data \
 && chmod 0700 /data/acl
COPY docker/healthcheck.py /usr/local/bin/swarm-healthcheck
RUN chmod 0755 /usr/local/bin/swarm-healthcheck
USER swarm
# Run folders go to /data/runs, credentials to /data/acl (named volumes in docker-compose.yml).
WORKDIR /data
# 7447: Zenoh (router); 9090, 9877: the dashboard's web viewer and its gRPC stream.
EXPOSE 7447 9090 9877
CMD ["swarm", "--help"]

# --- the agent image (`--target agent`): `swarm agent` only ---------------------------------
FROM run AS agent
COPY --from=build-agent /opt/venv /opt/venv

# --- the full image (the default, last stage): every swarm process --------------------------
FROM run
COPY --from=build /opt/venv /opt/venv
