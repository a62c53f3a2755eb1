#!/usr/bin/env bash
# fleet-certs.sh: issue a fleet CA and per-node certificates for the mesh's mutual TLS
# (docs/security.md). Needs the openssl command-line tool (1.1.1 or 3.x).
#
#   scripts/fleet-certs.sh [--days N] [--ca-days N] [--ca-name TEXT] [--force] DIR NAME[,SAN...]...
#
# In DIR it writes ca.crt and ca.key (only if DIR has no ca.key yet; otherwise the CA
# there issues the new certificates), and for every NAME: NAME.crt and NAME.key. NAME is
# the certificate's common name: a robot's id, an operator's or observer's name; it
# follows the id rule [A-Za-z0-9_-]{1,32}. Every certificate gets the subject
# alternative name DNS:NAME, plus any SAN written after the name, comma separated, in
# openssl's syntax: r1,IP:192.168.1.21,DNS:r1.lab. (The mesh does not verify names on
# connect, so the extra SANs are only for other tools.)
#
# Keys are EC P-256 (PKCS#8 PEM), mode 600. An existing NAME.crt is kept unless --force
# is given (then the name is issued again with a new key: a rotation).
# Keep ca.key off the robots: each robot needs ca.crt, its own NAME.crt and NAME.key.
set -euo pipefail

days=825
ca_days=3650
ca_name="robot-mesh fleet CA"
force=0

usage() {
    sed -n '2,20p' "$0" | sed 's/^# \{0,1\}//'
    exit "${1:-2}"
}

while [ $# -gt 0 ]; do
    case "$1" in
        --days) days="$2"; shift 2 ;;
        --ca-days) ca_days="$2"; shift 2 ;;
        --ca-name) ca_name="$2"; shift 2 ;;
        --force) force=1; shift ;;
        -h|--help) usage 0 ;;
        --) shift; break ;;
        -*) echo "fleet-certs.sh: unknown option $1" >&2; usage 2 ;;
        *) break ;;
    esac
done
[ $# -ge 1 ] || usage 2
dir="$1"
shift
case "$days$ca_days" in
    *[!0-9]*|"") echo "fleet-certs.sh: --days and --ca-days take a whole number of days" >&2; exit 2 ;;
esac
command -v openssl >/dev/null || { echo "fleet-certs.sh: openssl is not on PATH" >&2; exit 1; }

umask 077
mkdir -p "$dir"
tmp="$(mktemp -d)"
trap 'rm -rf "$tmp"' EXIT

if [ ! -e "$dir/ca.key" ]; then
    openssl genpkey -algorithm EC -pkeyopt ec_paramgen_curve:P-256 -out "$dir/ca.key" 2>/dev/null
    cat >"$tmp/ca.ext" <<EOF
basicConstraints = critical, CA:TRUE, pathlen:0
keyUsage = critical, keyCertSign, cRLSign
subjectKeyIdentifier = hash
EOF
    openssl req -new -key "$dir/ca.key" -subj "/CN=$ca_name" -out "$tmp/ca.csr"
    openssl x509 -req -in "$tmp/ca.csr" -signkey "$dir/ca.key" -days "$ca_days" -sha256 \
        -set_serial "0x$(openssl rand -hex 16)" -extfile "$tmp/ca.ext" -out "$dir/ca.crt" 2>/dev/null
    chmod 644 "$dir/ca.crt"
    echo "fleet CA: $dir/ca.crt (key $dir/ca.key: keep it off the robots)"
elif [ ! -e "$dir/ca.crt" ]; then
    echo "fleet-certs.sh: $dir/ca.key exists but $dir/ca.crt does not" >&2
    exit 1
fi

for spec in "$@"; do
    name="${spec%%,*}"
    extra=""
    [ "$spec" != "$name" ] && extra=",${spec#*,}"
    if ! [[ "$name" =~ ^[A-Za-z0-9_-]{1,32}$ ]]; then
        echo "fleet-certs.sh: $name: a name uses only A-Z, a-z, 0-9, '_' and '-' (1 to 32 of them)" >&2
        exit 2
    fi
    if [ -e "$dir/$name.crt" ] && [ "$force" = 0 ]; then
        echo "$name: $dir/$name.crt exists, kept (--force issues it again)"
        continue
    fi
    openssl genpkey -algorithm EC -pkeyopt ec_paramgen_curve:P-256 -out "$tmp/$name.key" 2>/dev/null
    cat >"$tmp/$name.ext" <<EOF
basicConstraints = critical, CA:FALSE
keyUsage = critical, digitalSignature
extendedKeyUsage = serverAuth, clientAuth
subjectAltName = DNS:$name$extra
subjectKeyIdentifier = hash
authorityKeyIdentifier = keyid
EOF
    openssl req -new -key "$tmp/$name.key" -subj "/CN=$name" -out "$tmp/$name.csr"
    openssl x509 -req -in "$tmp/$name.csr" -CA "$dir/ca.crt" -CAkey "$dir/ca.key" -days "$days" -sha256 \
        -set_serial "0x$(openssl rand -hex 16)" -extfile "$tmp/$name.ext" -out "$tmp/$name.crt" 2>/dev/null
    mv "$tmp/$name.key" "$dir/$name.key"
    mv "$tmp/$name.crt" "$dir/$name.crt"
    chmod 600 "$dir/$name.key"
    chmod 644 "$dir/$name.crt"
    echo "$name: $dir/$name.crt, $dir/$name.key"
done
