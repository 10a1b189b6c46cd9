#!/usr/bin/env bash
# A throwaway PostgreSQL cluster under target/pg/ for the server's PostgreSQL tests
# (server/src/db/postgres.rs reads its URL from POMMER_TEST_POSTGRES). Run from anywhere:
#
#   eval "$(bash tools/pg.sh start)"  # install if need be, start (or reuse) it, export the URL
#   bash tools/pg.sh url              # the export line of the running cluster (exit 1: none)
#   bash tools/pg.sh stop             # stop it and delete target/pg
#
# Only the export line goes to stdout, so that `eval` works; everything else to stderr.
# The cluster trusts every local connection and does not fsync: it is for tests only.
set -euo pipefail
cd "$(dirname "$0")/.."

root=target/pg
say() { echo "tools/pg.sh: $*" >&2; }

# Debian keeps the server binaries (initdb, pg_ctl, postgres) off PATH, one folder per
# major version: take the newest.
bindir() { ls -d /usr/lib/postgresql/*/bin 2>/dev/null | sort -V | tail -n 1; }

# initdb and postgres refuse to run as root: then they run as the `postgres` system user.
as_pg() {
    if [ "$(id -u)" = 0 ]; then
        (cd / && runuser -u postgres -- "$@")
    else
        "$@"
    fi
}

pg() { as_pg "$(bindir)/$1" "${@:2}"; }

data() { echo "$(readlink -f "$root")/data"; }

running() { [ -f "$(data)/postmaster.pid" ] && pg pg_ctl -D "$(data)" status >/dev/null 2>&1; }

export_line() {
    # Line 4 of postmaster.pid is the port the server listens on.
    local port
    port=$(sed -n 4p "$(data)/postmaster.pid")
    echo "export POMMER_TEST_POSTGRES=postgres://pommer@127.0.0.1:$port/postgres"
}

# The first port from 54329 up that nothing on 127.0.0.1 answers on.
free_port() {
    local p
    for p in $(seq 54329 54429); do
        if ! (exec 3<>"/dev/tcp/127.0.0.1/$p") 2>/dev/null; then
            echo "$p"
            return
        fi
    done
    say "no free port in 54329-54429"
    return 1
}

start() {
    if [ -z "$(bindir)" ] || [ ! -x "$(bindir)/initdb" ]; then
        say "installing PostgreSQL (apt-get install postgresql)"
        apt-get update -qq >&2
        DEBIAN_FRONTEND=noninteractive apt-get install -y -qq postgresql >&2
    fi
    if [ "$(id -u)" = 0 ] && ! id postgres >/dev/null 2>&1; then
        useradd --system --no-create-home --shell /usr/sbin/nologin postgres
    fi
    if [ -d "$root" ] && running; then
        export_line
        return
    fi
    mkdir -p target
    if [ ! -d "$root/data" ]; then
        rm -rf "$root"
        mkdir -p "$root"
        if [ "$(id -u)" = 0 ]; then
            chown postgres: "$root"
            # The postgres user must reach target/pg: where a folder above the checkout
            # shuts it out, the cluster lives in /tmp and target/pg links to it.
            if ! runuser -u postgres -- test -w "$(readlink -f "$root")"; then
                rmdir "$root"
                ln -s "$(mktemp -d /tmp/pommer-pg.XXXXXX)" "$root"
                chown postgres: "$(readlink -f "$root")"
            fi
        fi
        as_pg mkdir -p "$(readlink -f "$root")/run"
        # Its progress report (stdout) is noise; its errors go to stderr.
        pg initdb -D "$(data)" --auth=trust -U pommer -E UTF8 --locale=C --no-sync >/dev/null
        cat >>"$(data)/postgresql.conf" <<EOF
# tools/pg.sh: a test cluster, reached over TCP on 127.0.0.1 (the port is given at start).
listen_addresses = '127.0.0.1'
unix_socket_directories = '$(readlink -f "$root")/run'
max_connections = 200
fsync = off
synchronous_commit = off
full_page_writes = off
EOF
    fi
    # A port is picked at each start: the one of a previous run may have been taken since.
    local port
    port=$(free_port)
    if ! pg pg_ctl -D "$(data)" -w -t 60 -l "$(readlink -f "$root")/log" -o "-p $port" start >&2; then
        say "PostgreSQL did not start; the end of $root/log:"
        tail -n 30 "$root/log" >&2 || true
        exit 1
    fi
    export_line
}

stop() {
    if [ -d "$root" ] && [ -f "$(data)/postmaster.pid" ]; then
        pg pg_ctl -D "$(data)" -w stop -m fast >&2 || true
    fi
    if [ -L "$root" ]; then
        rm -rf "$(readlink -f "$root")"
    fi
    rm -rf "$root"
}

case "${1:-}" in
    start) start ;;
    stop) stop ;;
    url)
        if [ -d "$root" ] && running; then export_line; else say "no cluster is running"; exit 1; fi
        ;;
    *)
        say "usage: bash tools/pg.sh start|stop|url"
        exit 2
        ;;
esac
