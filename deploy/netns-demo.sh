#!/usr/bin/env bash
# A multi-host swarm on one machine: every host is a Linux network namespace of its own.
#
#   sudo deploy/netns-demo.sh [--agents N] [--json] [--prefix NAME]
#
# Namespaces (all named PREFIX-*, default PREFIX=aicbba<pid>): a switch (one bridge, no address),
# r0 (router 0 and the orchestrator), r1 (router 1, itself connected to r0: "a router per robot
# group") and one per agent a0..a(N-1), each joined to the switch by a veth pair on the private
# subnet 10.213.0.0/24. Agents of the first half connect to r0, the others to r1. Then
# deploy/netns_demo.py, in r0, runs the phases: a mission; a mission with 20 % packet loss on a1's
# link (iptables' statistic match); a2's link cut (detected, its tasks reallocated) and restored
# (a2 rejoins); a partition of the two router groups, healed to one agreement.
#
# Needs root, ip netns, iptables and the aicbba package. Cleans up (processes it started, by pid,
# then its namespaces) on every exit: success, failure, Ctrl-C, SIGTERM.
set -euo pipefail
cd "$(dirname "$0")/.."

AGENTS=4 JSON="" PREFIX="aicbba$$" PY="${PYTHON:-python3}"
while [ $# -gt 0 ]; do
  case "$1" in
    --agents) AGENTS="$2"; shift 2 ;;
    --json) JSON="--json"; shift ;;
    --prefix) PREFIX="$2"; shift 2 ;;
    *) echo "error: unknown argument '$1' (known: --agents N, --json, --prefix NAME)" >&2; exit 2 ;;
  esac
done
[ "$(id -u)" = 0 ] || { echo "error: needs root (ip netns, iptables)" >&2; exit 2; }
command -v iptables >/dev/null || { echo "error: iptables is not installed" >&2; exit 2; }
[ "$AGENTS" -ge 4 ] 2>/dev/null || { echo "error: --agents: at least 4" >&2; exit 2; }
[ "$AGENTS" -le 40 ] || { echo "error: --agents: at most 40" >&2; exit 2; }

SUBNET=10.213.0
LOGDIR=$(mktemp -d "/tmp/${PREFIX}.XXXX")
PIDS=() NSS=()
log() { [ -n "$JSON" ] || echo "$*" >&2; }

cleanup() {
  local code=$?
  trap - EXIT INT TERM
  for pid in "${PIDS[@]}"; do kill -TERM "$pid" 2>/dev/null || true; done
  for _ in $(seq 50); do
    alive=0; for pid in "${PIDS[@]}"; do kill -0 "$pid" 2>/dev/null && alive=1; done
    [ $alive = 0 ] && break; sleep 0.1
  done
  for pid in "${PIDS[@]}"; do kill -KILL "$pid" 2>/dev/null || true; done
  wait 2>/dev/null || true
  for ns in "${NSS[@]}"; do ip netns del "$ns" 2>/dev/null || true; done
  [ $code = 0 ] || { echo "logs kept in $LOGDIR" >&2; exit $code; }
  rm -rf "$LOGDIR"
  exit $code
}
trap cleanup EXIT
trap 'exit 130' INT
trap 'exit 143' TERM

SW="$PREFIX-sw"
ip netns add "$SW"; NSS+=("$SW")
ip -n "$SW" link add br0 type bridge
ip -n "$SW" link set br0 up
ip -n "$SW" link set lo up

host() {  # host NAME ADDRESS: a namespace joined to the switch, eth0 = ADDRESS/24
  local ns="$PREFIX-$1"
  ip netns add "$ns"; NSS+=("$ns")
  ip link add "v$$-$1" netns "$ns" type veth peer name "p-$1" netns "$SW"
  ip -n "$ns" link set "v$$-$1" name eth0
  ip -n "$ns" addr add "$2/24" dev eth0
  ip -n "$ns" link set lo up
  ip -n "$ns" link set eth0 up
  ip -n "$SW" link set "p-$1" master br0 up
}

start() {  # start NAME NS CMD...: a process in namespace NS, its output in LOGDIR/NAME.log
  local name="$1" ns="$2"; shift 2
  ip netns exec "$ns" env PYTHONPATH="$PWD${PYTHONPATH:+:$PYTHONPATH}" "$@" >"$LOGDIR/$name.log" 2>&1 &
  PIDS+=("$!")
}

host r0 "$SUBNET.1"
host r1 "$SUBNET.2"
IDS=()
for i in $(seq 0 $((AGENTS - 1))); do host "a$i" "$SUBNET.$((10 + i))"; IDS+=("a$i"); done
log "namespaces: ${NSS[*]}"

R0="tcp/$SUBNET.1:7447" R1="tcp/$SUBNET.2:7447"
start r0 "$PREFIX-r0" "$PY" -m cli.main router -l "$R0" --no-multicast-scouting
start r1 "$PREFIX-r1" "$PY" -m cli.main router -l "$R1" -e "$R0" --no-multicast-scouting
SWARM="netns-$$"
for i in $(seq 0 $((AGENTS - 1))); do
  ep=$R0; [ "$i" -ge $((AGENTS / 2)) ] && ep=$R1
  start "a$i" "$PREFIX-a$i" "$PY" -m aicbba_daemon.daemon.entry --id "a$i" --swarm "$SWARM" -e "$ep" \
    --no-multicast-scouting
done
log "routers r0 ($R0), r1 ($R1, connected to r0); agents ${IDS[*]}; phases follow"

ids=$(IFS=,; echo "${IDS[*]}")
ip netns exec "$PREFIX-r0" env PYTHONPATH="$PWD${PYTHONPATH:+:$PYTHONPATH}" "$PY" deploy/netns_demo.py \
  --endpoint "$R0" --swarm "$SWARM" --agents "$ids" --prefix "$PREFIX" --router-peer "$SUBNET.1" $JSON &
PIDS+=("$!")
wait "$!"
