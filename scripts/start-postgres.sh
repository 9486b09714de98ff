#!/usr/bin/env bash
# Install (if missing) and start Debian's PostgreSQL on 127.0.0.1:5432 with a role for the tests,
# then print the URL the tests read from STUDY_APP_TEST_POSTGRES_URL.
# Usage: eval "$(scripts/start-postgres.sh)"     (needs root, as on the lab machines and CI)
set -euo pipefail

log() { echo "start-postgres: $*" >&2; }

if ! ls /usr/lib/postgresql/*/bin/postgres >/dev/null 2>&1; then
    log "installing postgresql with apt-get"
    apt-get update -qq >&2
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq postgresql >&2
fi

version=$(ls /usr/lib/postgresql | sort -V | tail -1)
if ! pg_lsclusters -h 2>/dev/null | grep -q "^${version} main"; then
    log "creating cluster ${version}/main"
    pg_createcluster "${version}" main >&2
fi
if ! pg_lsclusters -h | grep -q "^${version} main .* online"; then
    log "starting cluster ${version}/main"
    pg_ctlcluster "${version}" main start >&2
fi

for _ in $(seq 1 30); do
    if su postgres -c "psql -qtAc 'SELECT 1'" >/dev/null 2>&1; then break; fi
    sleep 1
done

su postgres -c "psql -qtAc \"DO \\\$\\\$ BEGIN
    IF NOT EXISTS (SELECT FROM pg_roles WHERE rolname = 'study_app') THEN
        CREATE ROLE study_app LOGIN CREATEDB PASSWORD 'study_app';
    END IF;
    IF NOT EXISTS (SELECT FROM pg_roles WHERE rolname = 'study_app_runtime') THEN
        CREATE ROLE study_app_runtime LOGIN PASSWORD 'study_app_runtime';
    END IF;
END \\\$\\\$;\"" >&2
# The tests drop each database WITH (FORCE), which ends every session on it; sessions of the
# app role (study_app_runtime) left by a test belong to another role, and ending them needs this.
su postgres -c "psql -qtAc 'GRANT pg_signal_backend TO study_app;'" >&2

echo "export STUDY_APP_TEST_POSTGRES_URL=postgresql+psycopg://study_app:study_app@127.0.0.1:5432/postgres"
# The role the app serves with in tests/security/test_audit_chain.py: it owns nothing.
echo "export STUDY_APP_TEST_POSTGRES_APP_ROLE=study_app_runtime"
