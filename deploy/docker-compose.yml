# A router, four agent daemons (the bundled default scenario's a0..a3) and an orchestrator that
# publishes the mission and prints the assignment, each in its own container.
#
#   docker compose -f deploy/docker-compose.yml up --build --abort-on-container-exit --exit-code-from orchestrator
#
# More agents: copy an agent service with the next id (the scenario must contain that id).
# With authentication: mount deploy/zenoh and add `-c /app/deploy/zenoh/router-usrpwd.json5`
# to the router and `-c /app/deploy/zenoh/agent-usrpwd.json5` to every client (see README.md).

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
    command: ["router", "-l", "tcp/0.0.0.0:7447", "--no-multicast-scouting"]
    ports: ["7447:7447"]
    stop_signal: SIGTERM

  a0:
    <<: *agent
    command: ["--id", "a0", "--swarm", "fleet", "-e", "tcp/router:7447", "--no-multicast-scouting"]
  a1:
    <<: *agent
    command: ["--id", "a1", "--swarm", "fleet", "-e", "tcp/router:7447", "--no-multicast-scouting"]
  a2:
    <<: *agent
    command: ["--id", "a2", "--swarm", "fleet", "-e", "tcp/router:7447", "--no-multicast-scouting"]
  a3:
    <<: *agent
    command: ["--id", "a3", "--swarm", "fleet", "-e", "tcp/router:7447", "--no-multicast-scouting"]

  orchestrator:
    image: aicbba:latest
    build: *build
    depends_on: [router, a0, a1, a2, a3]
    # the bundled default scenario; mount a directory and pass its file to run your own
    command: ["swarm", "run", "--swarm", "fleet", "-e", "tcp/router:7447", "--no-spawn",
              "--startup-timeout", "60", "--timeout", "60", "--json"]
    restart: "no"
