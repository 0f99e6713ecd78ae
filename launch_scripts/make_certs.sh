#!/usr/bin/env bash
# The certificates of the Zenoh router's LAN door (params/zenoh.yaml router.lan.tls, docs/zenoh.md):
# a CA of the robot's own, the router's certificate for its LAN address, and one client
# certificate per laptop (its common name is the name zenoh.yaml's `clients` lists).
#
#   launch_scripts/make_certs.sh DIR ROBOT_ADDRESS CLIENT...
#   launch_scripts/make_certs.sh params/certs 192.168.1.10 laptop
#
# Writes DIR/ca.pem, DIR/router.pem, DIR/router.key and DIR/<client>.pem, DIR/<client>.key;
# an existing CA in DIR is kept (new clients are signed by it). Give each laptop its two files
# and ca.pem; keep ca.key off the robot once the laptops have theirs. EC P-256, 825 days.
set -euo pipefail
if [[ $# -lt 3 ]]; then
    sed -n '2,11p' "$0" | sed 's/^# \{0,1\}//' >&2
    exit 2
fi
dir="$1" address="$2"
shift 2
if ! command -v openssl >/dev/null; then
    echo "make_certs: installing openssl (Debian package)" >&2
    if [[ $(id -u) == 0 ]]; then sudo=(); else sudo=(sudo); fi
    "${sudo[@]}" apt-get update -qq
    DEBIAN_FRONTEND=noninteractive "${sudo[@]}" apt-get install -y -qq --no-install-recommends openssl
fi
mkdir -p "$dir"
umask 077
days=825
key() { openssl genpkey -algorithm EC -pkeyopt ec_paramgen_curve:P-256 -out "$1" 2>/dev/null; }

if [[ ! -f "$dir/ca.pem" ]]; then
    key "$dir/ca.key"
    openssl req -x509 -new -key "$dir/ca.key" -sha256 -days "$days" -subj "/CN=l04 robot CA" \
        -addext "basicConstraints=critical,CA:TRUE" -addext "keyUsage=critical,keyCertSign,cRLSign" \
        -out "$dir/ca.pem"
fi

# sign NAME SUBJECT_ALT_NAME EXTENDED_KEY_USAGE
sign() {
    local name="$1" san="$2" usage="$3" ext
    ext="$(mktemp)"
    printf 'basicConstraints=critical,CA:FALSE\nkeyUsage=critical,digitalSignature\nextendedKeyUsage=%s\n%s\n' "$usage" "$san" > "$ext"
    key "$dir/$name.key"
    openssl req -new -key "$dir/$name.key" -subj "/CN=$name" -out "$dir/$name.csr"
    openssl x509 -req -in "$dir/$name.csr" -CA "$dir/ca.pem" -CAkey "$dir/ca.key" -CAcreateserial \
        -days "$days" -sha256 -extfile "$ext" -out "$dir/$name.pem" 2>/dev/null
    rm -f "$dir/$name.csr" "$ext"
}

# The router's name is its address: laptops connect to tls/<address>:<port> and check it.
if [[ "$address" =~ ^[0-9.]+$ || "$address" == *:* ]]; then san="subjectAltName=IP:$address"; else san="subjectAltName=DNS:$address"; fi
sign router "$san" serverAuth
for client in "$@"; do
    [[ "$client" =~ ^[A-Za-z0-9_.-]+$ ]] || { echo "make_certs: client name '$client': letters, digits, . _ - only" >&2; exit 2; }
    [[ "$client" != router && "$client" != ca ]] || { echo "make_certs: '$client' is taken" >&2; exit 2; }
    sign "$client" "" clientAuth
done
chmod 644 "$dir"/*.pem
echo "make_certs: $dir: ca.pem, router.pem/.key ($address), clients: $*"
