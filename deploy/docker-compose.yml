# A router, four agent daemons (the bundled default scenario's a0..a3) and an orchestrator, each in
# its own container, over mutual TLS with access control: every container mounts only the CA
# certificate and its own identity (certificate, key, zenoh config) from deploy/identities/.
#
# 1. Identities (once; written by the image's own user, uid 10001, so the containers can read the keys):
#      docker build -f deploy/Dockerfile -t aicbba:latest .
#      docker run --rm -v "$PWD/deploy/identities:/out" aicbba:latest deploy init \
#          --agents a0,a1,a2,a3 --endpoint tls/router:7447 --swarm fleet --out /out
# 2. The swarm:
#      docker compose -f deploy/docker-compose.yml up --abort-on-container-exit --exit-code-from orchestrator
#
# More agents: give deploy init the longer --agents list and copy an agent service with the next id
# (the scenario must contain that id).

x-build: &build
  context: ..
  dockerfile: deploy/Dockerfile

x-agent: &agent
  image: aicbba:latest
  build: *build
  entrypoint: ["python", "-m", "aicbba_daemon.daemon.entry"]
  depends_on: [router]
  restart: on-failure
  stop_signal: SIGTERM
  stop_grace_period: 5s
  mem_limit: 128m

services:
  router:
    build: *build
    image: aicbba:latest
    command: ["router", "-c", "/identities/router.json5", "-l", "tls/0.0.0.0:7447"]
    ports: ["7447:7447"]
    stop_signal: SIGTERM
    volumes:
      - ./identities/ca.pem:/identities/ca.pem:ro
      - ./identities/router.pem:/identities/router.pem:ro
      - ./identities/router.key:/identities/router.key:ro
      - ./identities/router.json5:/identities/router.json5:ro

  a0:
    <<: *agent
    command: ["--id", "a0", "--swarm", "fleet", "-c", "/identities/a0.json5"]
    volumes:
      - ./identities/ca.pem:/identities/ca.pem:ro
      - ./identities/a0.pem:/identities/a0.pem:ro
      - ./identities/a0.key:/identities/a0.key:ro
      - ./identities/a0.json5:/identities/a0.json5:ro
  a1:
    <<: *agent
    command: ["--id", "a1", "--swarm", "fleet", "-c", "/identities/a1.json5"]
    volumes:
      - ./identities/ca.pem:/identities/ca.pem:ro
      - ./identities/a1.pem:/identities/a1.pem:ro
      - ./identities/a1.key:/identities/a1.key:ro
      - ./identities/a1.json5:/identities/a1.json5:ro
  a2:
    <<: *agent
    command: ["--id", "a2", "--swarm", "fleet", "-c", "/identities/a2.json5"]
    volumes:
      - ./identities/ca.pem:/identities/ca.pem:ro
      - ./identities/a2.pem:/identities/a2.pem:ro
      - ./identities/a2.key:/identities/a2.key:ro
      - ./identities/a2.json5:/identities/a2.json5:ro
  a3:
    <<: *agent
    command: ["--id", "a3", "--swarm", "fleet", "-c", "/identities/a3.json5"]
    volumes:
      - ./identities/ca.pem:/identities/ca.pem:ro
      - ./identities/a3.pem:/identities/a3.pem:ro
      - ./identities/a3.key:/identities/a3.key:ro
      - ./identities/a3.json5:/identities/a3.json5:ro

  orchestrator:
    image: aicbba:latest
    build: *build
    depends_on: [router, a0, a1, a2, a3]
    # the bundled default scenario; mount a directory and pass its file to run your own
    command: ["swarm", "run", "--swarm", "fleet", "-c", "/identities/orchestrator.json5", "--no-spawn",
              "--startup-timeout", "60", "--timeout", "60", "--json"]
    restart: "no"
    volumes:
      - ./identities/ca.pem:/identities/ca.pem:ro
      - ./identities/orchestrator.pem:/identities/orchestrator.pem:ro
      - ./identities/orchestrator.key:/identities/orchestrator.key:ro
      - ./identities/orchestrator.json5:/identities/orchestrator.json5:ro
