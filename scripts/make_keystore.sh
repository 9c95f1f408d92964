#!/usr/bin/env bash
# Make an SROS2 keystore for the consensus robots with openssl alone.
#
#   scripts/make_keystore.sh KEYSTORE_DIR [ROBOTS=6] [--days DAYS]
#
# The layout is the one `ros2 security create_keystore` / `create_enclave`
# write, so an apt-installed ROS 2 Jazzy with a security-enabled DDS takes it
# as it is:
#
#   KEYSTORE_DIR/public/{ca,identity_ca,permissions_ca}.cert.pem
#   KEYSTORE_DIR/private/{ca,identity_ca,permissions_ca}.key.pem
#   KEYSTORE_DIR/enclaves/governance.{xml,p7s}
#   KEYSTORE_DIR/enclaves/robot<i>/agent/   one enclave per robot's agent
#   KEYSTORE_DIR/enclaves/sim/              the simulator
#     cert.pem key.pem identity_ca.cert.pem permissions_ca.cert.pem
#     governance.p7s permissions.xml permissions.p7s
#
# One CA (an EC prime256v1 key, as sros2 makes) is both the identity and the
# permissions CA.  Governance: no unauthenticated participants, join access
# control, discovery, liveliness and data encrypted.  Each agent's
# permissions allow it to publish only its own robot's topics (cmd_vel and
# its consensus/pose, twist and status broadcasts) and to subscribe only to
# its own odom and scan, to every robot's consensus/pose and to /clock; the
# simulator may publish /clock, odom, scans and markers and read cmd_vel and
# statuses.  Everything else is denied.
#
# Use (on a ROS 2 Jazzy install whose DDS has the security plugins):
#   export ROS_SECURITY_KEYSTORE=KEYSTORE_DIR ROS_SECURITY_ENABLE=true
#   export ROS_SECURITY_STRATEGY=Enforce
#   ros2 run consensus_agent agent --ros-args -p id:=1 -r __ns:=/robot1 \
#       --enclave /robot1/agent
# Keep private/ off the robots: copy only public/ and the robot's enclave.
set -euo pipefail

usage() {
    echo "usage: $0 KEYSTORE_DIR [ROBOTS] [--days DAYS]" >&2
    exit 2
}

[ $# -ge 1 ] || usage
KEYSTORE="$1"
shift
ROBOTS=6
DAYS=3650
while [ $# -gt 0 ]; do
    case "$1" in
        --days) [ $# -ge 2 ] || usage; DAYS="$2"; shift 2 ;;
        -h|--help) usage ;;
        *) ROBOTS="$1"; shift ;;
    esac
done
case "$ROBOTS" in ''|*[!0-9]*) echo "ROBOTS must be a whole number, got '$ROBOTS'" >&2; exit 2 ;; esac
case "$DAYS" in ''|*[!0-9]*) echo "--days must be a whole number, got '$DAYS'" >&2; exit 2 ;; esac
[ "$ROBOTS" -ge 1 ] || { echo "ROBOTS must be >= 1" >&2; exit 2; }
command -v openssl >/dev/null || { echo "openssl is needed (apt-get install openssl)" >&2; exit 2; }
if [ -e "$KEYSTORE/private/ca.key.pem" ]; then
    echo "$KEYSTORE already holds a keystore; refusing to overwrite it" >&2
    exit 2
fi

mkdir -p "$KEYSTORE/public" "$KEYSTORE/private" "$KEYSTORE/enclaves"
umask 077
PUB="$KEYSTORE/public"
PRIV="$KEYSTORE/private"
ENC="$KEYSTORE/enclaves"
NOT_BEFORE="$(date -u +%Y-%m-%dT%H:%M:%S)"
NOT_AFTER="$(date -u -d "+$DAYS days" +%Y-%m-%dT%H:%M:%S)"

echo "[keystore] CA in $PUB and $PRIV"
openssl ecparam -name prime256v1 -genkey -noout -out "$PRIV/ca.key.pem"
openssl req -x509 -new -key "$PRIV/ca.key.pem" -out "$PUB/ca.cert.pem" -days "$DAYS" \
    -sha256 -subj "/CN=consensus_agent CA" 2>/dev/null
for role in identity_ca permissions_ca; do
    ln -sf ca.cert.pem "$PUB/$role.cert.pem"
    ln -sf ca.key.pem "$PRIV/$role.key.pem"
done

sign() {  # sign XML_IN P7S_OUT
    openssl smime -sign -text -in "$1" -out "$2" -signer "$PUB/ca.cert.pem" \
        -inkey "$PRIV/ca.key.pem"
}

cat > "$ENC/governance.xml" <<'EOF'
<?xml version="1.0" encoding="UTF-8"?>
<dds xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance"
     xsi:noNamespaceSchemaLocation="http://www.omg.org/spec/DDS-SECURITY/20170901/omg_shared_ca_governance.xsd">
  <domain_access_rules>
    <domain_rule>
      <domains><id_range><min>0</min><max>230</max></id_range></domains>
      <allow_unauthenticated_participants>false</allow_unauthenticated_participants>
      <enable_join_access_control>true</enable_join_access_control>
      <discovery_protection_kind>ENCRYPT</discovery_protection_kind>
      <liveliness_protection_kind>ENCRYPT</liveliness_protection_kind>
      <rtps_protection_kind>SIGN</rtps_protection_kind>
      <topic_access_rules>
        <topic_rule>
          <topic_expression>*</topic_expression>
          <enable_discovery_protection>true</enable_discovery_protection>
          <enable_liveliness_protection>true</enable_liveliness_protection>
          <enable_read_access_control>true</enable_read_access_control>
          <enable_write_access_control>true</enable_write_access_control>
          <metadata_protection_kind>ENCRYPT</metadata_protection_kind>
          <data_protection_kind>ENCRYPT</data_protection_kind>
        </topic_rule>
      </topic_access_rules>
    </domain_rule>
  </domain_access_rules>
</dds>
EOF
sign "$ENC/governance.xml" "$ENC/governance.p7s"

topics() {  # one <topic> line per argument
    for t in "$@"; do printf '              <topic>%s</topic>\n' "$t"; done
}

permissions() {  # ENCLAVE PUBLISH... -- SUBSCRIBE...
    local enclave="$1"; shift
    local pub=() sub=() side=pub
    for t in "$@"; do
        if [ "$t" = "--" ]; then side=sub; continue; fi
        if [ "$side" = pub ]; then pub+=("$t"); else sub+=("$t"); fi
    done
    cat <<EOF
<?xml version="1.0" encoding="UTF-8"?>
<dds xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance"
     xsi:noNamespaceSchemaLocation="http://www.omg.org/spec/DDS-SECURITY/20170901/omg_shared_ca_permissions.xsd">
  <permissions>
    <grant name="$enclave">
      <subject_name>CN=$enclave</subject_name>
      <validity><not_before>$NOT_BEFORE</not_before><not_after>$NOT_AFTER</not_after></validity>
      <allow_rule>
        <domains><id_range><min>0</min><max>230</max></id_range></domains>
        <publish>
          <topics>
$(topics "${pub[@]}")
          </topics>
        </publish>
        <subscribe>
          <topics>
$(topics "${sub[@]}")
          </topics>
        </subscribe>
      </allow_rule>
      <default>DENY</default>
    </grant>
  </permissions>
</dds>
EOF
}

make_enclave() {  # ENCLAVE_PATH PUBLISH... -- SUBSCRIBE...
    local enclave="$1"
    local dir="$ENC${enclave}"
    mkdir -p "$dir"
    openssl ecparam -name prime256v1 -genkey -noout -out "$dir/key.pem"
    # "/" separates name parts in -subj; the enclave's own slashes are escaped.
    openssl req -new -key "$dir/key.pem" -subj "/CN=${enclave//\//\\/}" \
        -out "$dir/req.csr" 2>/dev/null
    openssl x509 -req -in "$dir/req.csr" -CA "$PUB/ca.cert.pem" -CAkey "$PRIV/ca.key.pem" \
        -CAcreateserial -CAserial "$PRIV/ca.srl" -days "$DAYS" -sha256 \
        -out "$dir/cert.pem" 2>/dev/null
    rm -f "$dir/req.csr"
    cp "$PUB/ca.cert.pem" "$dir/identity_ca.cert.pem"
    cp "$PUB/ca.cert.pem" "$dir/permissions_ca.cert.pem"
    cp "$ENC/governance.p7s" "$dir/governance.p7s"
    permissions "$@" > "$dir/permissions.xml"
    sign "$dir/permissions.xml" "$dir/permissions.p7s"
    echo "[keystore] enclave $enclave"
}

# What every ROS 2 node needs: discovery info, rosout, parameter events.
COMMON_PUB=(ros_discovery_info rt/rosout rt/parameter_events)
COMMON_SUB=(ros_discovery_info rt/parameter_events)

for i in $(seq 1 "$ROBOTS"); do
    ns="robot$i"
    make_enclave "/$ns/agent" \
        "${COMMON_PUB[@]}" "rt/$ns/cmd_vel" "rt/$ns/consensus/pose" "rt/$ns/consensus/twist" \
        "rt/$ns/consensus/status" "rr/$ns/agent/*" \
        -- \
        "${COMMON_SUB[@]}" "rt/$ns/odom" "rt/$ns/scan" "rt/robot*/consensus/pose" "rt/clock" \
        "rq/$ns/agent/*"
done
make_enclave "/sim" \
    "${COMMON_PUB[@]}" rt/clock "rt/robot*/odom" "rt/robot*/scan" rt/arena/markers "rr/sim/*" \
    -- \
    "${COMMON_SUB[@]}" "rt/robot*/cmd_vel" "rt/robot*/consensus/status" "rq/sim/*"

chmod -R go-rwx "$PRIV"
echo "[keystore] done: $KEYSTORE ($ROBOTS robots + sim, valid $DAYS days)"
