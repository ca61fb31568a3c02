#!/bin/sh
# Writes new random lubmon API keys into deploy/secrets/ (lubmon_metrics_key, lubmon_admin_key),
# replacing the local-try defaults. Then start the replicas and Prometheus on the new files
# ('docker compose up -d --force-recreate lubmon-1 lubmon-2 prometheus'). The old
# keys keep working until then: at start each replica's entrypoint installs the new keys with
# 'lubmon keyfile --replace', which revokes the older keys of the same names, so from that restart on the
# old ones stop working.
set -eu
dir=$(dirname "$0")/secrets
mkdir -p "$dir"
for name in lubmon_metrics_key lubmon_admin_key; do
  python3 -c 'import secrets; print(f"lbm_{secrets.token_hex(6)}_{secrets.token_urlsafe(32)}")' >"$dir/$name.new"
  chmod 0644 "$dir/$name.new"
  mv "$dir/$name.new" "$dir/$name"
  echo "wrote $dir/$name"
done
