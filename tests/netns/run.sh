#!/usr/bin/env bash
# The multi-host test (issue 13) and the chaos run (issue 28, chaos.py): one
# API process and two worker processes,
# each on its own "host" — a network namespace with its own address — and a
# PostgreSQL server on a fourth, all joined by veth pairs on one bridge.
#
#   tests/netns/run.sh [path/to/culdesac]    # default target/release/culdesac
#
#   10.213.T.1   the bridge, in the root namespace: the test's client and the
#                SQLite single-process reference run (127.0.0.1)
#   10.213.T.10  cds<T>-db   a throwaway PostgreSQL cluster (initdb in a
#                temporary directory, run as the postgres user)
#   10.213.T.11  cds<T>-api  culdesac serve --workers 0
#   10.213.T.21  cds<T>-w1   culdesac worker
#   10.213.T.22  cds<T>-w2   culdesac worker
#
# T is derived from this script's pid, so two runs do not collide. The
# workload, the SIGKILL and the checks are in driver.py. Everything made here
# (namespaces, veths, bridge, processes, the cluster, temporary files) is
# removed on exit, failed or not; KEEP=1 keeps the logs directory.
# VICTIM=helper kills the worker that does not coordinate the tuning job
# (default VICTIM=coordinator: the one that does; both hold a chunk).
# DRIVER=0 skips the multi-host test and runs only the chaos run; CHAOS=0
# the reverse.
#
# Needs root, iproute2 and PostgreSQL's server binaries
# (/usr/lib/postgresql/*/bin). Without them it prints a loud SKIPPED line and
# exits 0 — unless CI or CULDESAC_REQUIRE_POSTGRES is set (.ci/run sets
# both), where it fails instead. The machine's own PostgreSQL is not touched.
set -euo pipefail
cd "$(dirname "$0")/../.."

BIN=$(realpath "${1:-target/release/culdesac}")
required() { [ -n "${CI:-}" ] || { [ -n "${CULDESAC_REQUIRE_POSTGRES:-}" ] && [ "${CULDESAC_REQUIRE_POSTGRES}" != 0 ]; }; }
unavailable() {
    if required; then
        echo "FAILED: the multi-host test cannot run (CI or CULDESAC_REQUIRE_POSTGRES is set): $*" >&2
        exit 1
    fi
    printf '\n*** SKIPPED the multi-host test (tests/netns/run.sh): %s. Set CI=1 to make this a failure. ***\n\n' "$*" >&2
    exit 0
}

[ -x "$BIN" ] || { echo "no binary at $BIN (cargo build --release --locked first)" >&2; exit 1; }
[ "$(id -u)" = 0 ] || unavailable "it needs root for ip netns"
command -v ip >/dev/null || unavailable "no ip (iproute2)"
command -v psql >/dev/null || unavailable "no psql"
PGBIN=${PGBIN:-$(ls -d /usr/lib/postgresql/*/bin 2>/dev/null | sort -V | tail -1)}
[ -n "$PGBIN" ] && [ -x "$PGBIN/initdb" ] || unavailable "no PostgreSQL server binaries (initdb) under /usr/lib/postgresql"
id postgres >/dev/null 2>&1 || unavailable "no postgres user to run the throwaway cluster as"

T=$(($$ % 200 + 20))
NET=10.213.$T
BRIDGE=cds${T}br
declare -A IP=([db]=$NET.10 [api]=$NET.11 [w1]=$NET.21 [w2]=$NET.22)
made_ns=() made_links=() driver=
work=$(mktemp -d /tmp/culdesac-netns.XXXXXX)
pgdir=$(mktemp -d /tmp/culdesac-netns-pg.XXXXXX)

cleanup() {
    local status=$?
    set +e
    # The driver stops the processes it started (its finally blocks) on TERM.
    if [ -n "$driver" ] && kill -TERM "$driver" 2>/dev/null; then wait "$driver"; fi
    if [ -f "$pgdir/data/postmaster.pid" ]; then
        ip netns exec "cds$T-db" runuser -u postgres -- "$PGBIN/pg_ctl" -D "$pgdir/data" -m immediate -w stop >/dev/null 2>&1
    fi
    # Whatever still runs inside our namespaces was started by this run.
    for ns in "${made_ns[@]}"; do
        pids=$(ip netns pids "$ns" 2>/dev/null)
        # shellcheck disable=SC2086
        [ -n "$pids" ] && kill -9 $pids 2>/dev/null
    done
    for ns in "${made_ns[@]}"; do ip netns del "$ns"; done
    for link in "${made_links[@]}"; do ip link del "$link" 2>/dev/null; done
    rm -rf "$pgdir"
    if [ -n "${KEEP:-}" ]; then echo "logs kept in $work"; else rm -rf "$work"; fi
    exit "$status"
}
trap cleanup EXIT
trap 'exit 130' INT
trap 'exit 143' TERM

# The network: one bridge in the root namespace, a veth pair per host.
ip link add "$BRIDGE" type bridge 2>/dev/null || unavailable "cannot create a bridge ($BRIDGE)"
made_links+=("$BRIDGE")
ip addr add "$NET.1/24" dev "$BRIDGE"
ip link set "$BRIDGE" up
for role in db api w1 w2; do
    ns=cds$T-$role
    ip netns add "$ns" 2>/dev/null || unavailable "cannot create network namespace $ns"
    made_ns+=("$ns")
    ip link add "cds$T$role" type veth peer name eth0 netns "$ns"
    made_links+=("cds$T$role")
    ip link set "cds$T$role" master "$BRIDGE" up
    ip -n "$ns" addr add "${IP[$role]}/24" dev eth0
    ip -n "$ns" link set eth0 up
    ip -n "$ns" link set lo up
done

# PostgreSQL on the db host, listening on its veth address only.
chown postgres: "$pgdir"
runuser -u postgres -- "$PGBIN/initdb" -D "$pgdir/data" -U root -A trust -E UTF8 --no-sync \
    >"$work/initdb.log" 2>&1 || { cat "$work/initdb.log"; unavailable "initdb failed"; }
echo "host all all $NET.0/24 trust" >>"$pgdir/data/pg_hba.conf"
pgopts="-c listen_addresses=${IP[db]} -c port=5432 -c unix_socket_directories=$pgdir -c fsync=off"
pgctl="ip netns exec cds$T-db runuser -u postgres -- $PGBIN/pg_ctl -D $pgdir/data -l $pgdir/server.log -w -t 60"
if ! $pgctl -o "$pgopts" start >/dev/null; then
    cat "$pgdir/server.log"
    unavailable "the throwaway PostgreSQL cluster did not start"
fi
DATABASE="postgres://root@${IP[db]}:5432/culdesac"
# Created from the API host: the database is reached over the veths.
ip netns exec "cds$T-api" psql -q -h "${IP[db]}" -U root -d postgres -c "CREATE DATABASE culdesac"

# In the background, so a TERM or Ctrl-C reaches the trap at once.
status=0
if [ "${DRIVER:-1}" != 0 ]; then
    python3 tests/netns/driver.py --bin "$BIN" --work "$work" --database "$DATABASE" \
        --api "cds$T-api=${IP[api]}" --worker "w1=cds$T-w1=${IP[w1]}" --worker "w2=cds$T-w2=${IP[w2]}" \
        --victim "${VICTIM:-coordinator}" &
    driver=$!
    wait "$driver" || status=$?
    driver=
    [ "$status" = 0 ] || exit "$status"
fi

# The chaos run (issue 28), on the same hosts with a database of its own:
# PostgreSQL restarted twice (a fast stop, 2.5 s down, as long as a loaded
# server's restart took in the report), a worker SIGKILLed and restarted, the other
# worker's link cut for longer than the lease, the API SIGKILLed and
# restarted; every job must complete exactly once, as one SQLite process
# computes it. CHAOS=0 skips it.
[ "${CHAOS:-1}" = 0 ] && exit 0
ip netns exec "cds$T-api" psql -q -h "${IP[db]}" -U root -d postgres -c "CREATE DATABASE culdesac_chaos"
python3 tests/netns/chaos.py --bin "$BIN" --work "$work" --database "postgres://root@${IP[db]}:5432/culdesac_chaos" \
    --api "cds$T-api=${IP[api]}" --worker "w1=cds$T-w1=${IP[w1]}" --worker "w2=cds$T-w2=${IP[w2]}" \
    --restart-db "$pgctl -m fast stop && sleep 2.5 && $pgctl -o '$pgopts' start" \
    --link-down "ip link set cds${T}w2 down" --link-up "ip link set cds${T}w2 up" &
driver=$!
wait "$driver" || status=$?
driver=
exit "$status"
