#!/usr/bin/env bash
# Makes the DDS Security material of an Attractor deployment (Cyclone DDS's OMG DDS Security
# plugins: authentication, access control, cryptography), with openssl:
#
#   make-identities.sh DIR --daemon NAME --robot NAME:SKILL[,SKILL...]
#                          --controller NAME:SKILL[,SKILL...] --operator NAME --viewer NAME
#
# Every option is repeatable. In DIR:
#   ca/identity_ca.pem        the identity CA (signs every participant's certificate)
#   ca/permissions_ca.pem     the permissions CA (signs the governance and every permissions file)
#   ca/*_key.pem              the two CA keys: keep them off the robots (see README, Security)
#   ca/crl.pem                the identity CA's revocation list (see --revoke)
#   governance.p7s            the domain's rules, signed (governance.xml is the readable copy)
#   NAME/identity.pem         NAME's certificate, subject CN=NAME,OU=issue-SERIAL,O=Attractor
#                             (OU names the issue: permissions made for an earlier issue of
#                             NAME never match a later certificate)
#   NAME/identity_key.pem     NAME's private key (mode 600)
#   NAME/permissions.p7s      NAME's grants, signed (permissions.xml is the readable copy)
#   NAME/cyclonedds.xml       CYCLONEDDS_URI=file://DIR/NAME/cyclonedds.xml runs any Attractor
#                             program as NAME, on loopback like deploy/cyclonedds-loopback.xml
#                             (or pass --identity DIR/NAME to the program)
#   NAME/role                 daemon, robot, controller, operator, viewer or bench
#
# Roles (partitions are how skill grants ride on DDS, see dds/include/attractor/dds/qos.hpp):
#   daemon      reads batches and admin requests; the only writer of acks, models, replies and
#               status
#   robot       writes batches of its granted skills (partition attractor/batch/NAME/SKILL),
#               reads its own acknowledgements (attractor/ack/NAME) and status
#   controller  reads the models of its granted skills (partition attractor/model/SKILL), status
#   operator    sends any admin request (attractor/admin/rw/NAME and .../ro/NAME), reads its
#               own replies (attractor/reply/NAME), models of every skill and status
#   viewer      sends read-only admin requests only (attractor/admin/ro/NAME), reads its own
#               replies, models and status
#   bench       (--bench NAME) every client grant at once: batches of any robot and skill, acks,
#               models, any admin request, replies, status. For benchmarks that play robots,
#               controllers and an operator in one process (daemon_bench --secure); never give
#               it to a robot
#
# Options:
#   --days N            validity of the certificates and permissions made now (default 365)
#   --valid-until T     instead of --days: the end of validity, UTC, as YYYY-MM-DDTHH:MM:SS
#                       (a time in the past makes expired material, for tests)
#   --revoke NAME       revokes every certificate ever issued to NAME (the CA's index,
#                       ca/index.txt, lists them all; ca/crl.pem); every program started
#                       afterwards refuses NAME, NAME itself included (restart running ones)
#   --plugins DIR       where libdds_security_auth.so and its siblings are (default: found under
#                       the system's library folders)
#   --interface IF      the network interface written into the configurations (default lo)
#   --peer ADDR         a unicast discovery peer (repeatable; default 127.0.0.1 when IF is lo)
#
# Re-running on an existing DIR keeps its CAs and governance and (re)makes only the participants
# named, so adding a robot later is one more call. The CAs are made when DIR has none. Re-making
# a participant (e.g. a robot granted fewer skills) revokes its earlier certificates: the old
# files (key, certificate, permissions) no longer work anywhere once the CRL is copied and the
# daemon restarted, and the new certificate never takes the old permissions (a new subject).
set -euo pipefail

die() {
  echo "make-identities.sh: $*" >&2
  exit 2
}

[ $# -ge 1 ] || die "usage: make-identities.sh DIR [--daemon NAME] [--robot NAME:SKILL[,SKILL...]] [--controller NAME:SKILL[,SKILL...]] [--operator NAME] [--viewer NAME] [--days N | --valid-until YYYY-MM-DDTHH:MM:SS] [--revoke NAME] [--plugins DIR] [--interface IF] [--peer ADDR]"
command -v openssl >/dev/null || die "openssl not found (apt-get install openssl)"

dir="$1"
shift
case "$dir" in
  -*) die "DIR = \"$dir\": the first argument is the output folder, not an option" ;;
esac

participants=()  # "role name skills"
revoke=()
days=365
valid_until=""
plugins=""
interface="lo"
peers=()

name_ok() { [[ "$1" =~ ^[A-Za-z0-9_.-]{1,64}$ ]]; }
check_name() {
  name_ok "$2" || die "$1 \"$2\": a name must have 1..64 characters of [A-Za-z0-9_.-]"
}

while [ $# -gt 0 ]; do
  opt="$1"
  [ $# -ge 2 ] || die "$opt: needs a value"
  val="$2"
  shift 2
  case "$opt" in
    --daemon | --operator | --viewer | --bench)
      check_name "$opt" "$val"
      participants+=("${opt#--} $val -")
      ;;
    --robot | --controller)
      [[ "$val" == *:* ]] || die "$opt \"$val\": must be NAME:SKILL[,SKILL...]"
      name="${val%%:*}"
      skills="${val#*:}"
      check_name "$opt" "$name"
      [ -n "$skills" ] || die "$opt \"$val\": grants no skill (NAME:SKILL[,SKILL...])"
      IFS=',' read -r -a list <<<"$skills"
      for s in "${list[@]}"; do
        name_ok "$s" || die "$opt \"$val\": skill \"$s\" must have 1..64 characters of [A-Za-z0-9_.-]"
      done
      participants+=("${opt#--} $name $skills")
      ;;
    --days)
      [[ "$val" =~ ^[1-9][0-9]{0,4}$ ]] || die "--days \"$val\": must be a whole number in 1..99999"
      days="$val"
      ;;
    --valid-until)
      [[ "$val" =~ ^[0-9]{4}-[0-9]{2}-[0-9]{2}T[0-9]{2}:[0-9]{2}:[0-9]{2}$ ]] ||
        die "--valid-until \"$val\": must be YYYY-MM-DDTHH:MM:SS (UTC)"
      date -u -d "${val/T/ }" >/dev/null 2>&1 || die "--valid-until \"$val\": not a date"
      valid_until="$val"
      ;;
    --revoke)
      check_name "$opt" "$val"
      revoke+=("$val")
      ;;
    --plugins) plugins="$val" ;;
    --interface) interface="$val" ;;
    --peer) peers+=("$val") ;;
    *) die "unknown option \"$opt\" (see the comment at the top of this script)" ;;
  esac
done
[ ${#participants[@]} -gt 0 ] || [ ${#revoke[@]} -gt 0 ] ||
  die "nothing to make: give --daemon, --robot, --controller, --operator, --viewer or --revoke"

if [ -z "$plugins" ]; then
  for d in /usr/lib/*/libddsc0debian /usr/lib/*-linux-gnu /usr/local/lib /usr/lib; do
    if [ -f "$d/libdds_security_auth.so" ]; then
      plugins="$d"
      break
    fi
  done
  [ -n "$plugins" ] || die "libdds_security_auth.so not found (apt-get install libddsc0debian, or pass --plugins DIR)"
fi
for lib in auth ac crypto; do
  [ -f "$plugins/libdds_security_$lib.so" ] || die "--plugins $plugins: no libdds_security_$lib.so there"
done
if [ ${#peers[@]} -eq 0 ] && [ "$interface" = "lo" ]; then peers=("127.0.0.1"); fi

mkdir -p "$dir/ca"
dir="$(cd "$dir" && pwd)"
ca="$dir/ca"
umask 077

# Validity: openssl ca takes YYYYMMDDHHMMSSZ; permissions take YYYY-MM-DDTHH:MM:SS.
now_epoch="$(date -u +%s)"
if [ -n "$valid_until" ]; then
  end_epoch="$(date -u -d "${valid_until/T/ }" +%s)"
else
  end_epoch=$((now_epoch + days * 86400))
fi
start_epoch=$((now_epoch - 3600))  # an hour back: clocks of a fleet differ a little
if [ "$end_epoch" -le "$start_epoch" ]; then start_epoch=$((end_epoch - 86400)); fi
stamp() { date -u -d "@$1" +%Y%m%d%H%M%SZ; }
iso() { date -u -d "@$1" +%Y-%m-%dT%H:%M:%S; }

# ---- the two CAs (made once) -------------------------------------------------------------
cat >"$ca/openssl.cnf" <<EOF
[ ca ]
default_ca = identity_ca
[ identity_ca ]
dir = $ca
database = $ca/index.txt
serial = $ca/serial
crlnumber = $ca/crlnumber
new_certs_dir = $ca/issued
certificate = $ca/identity_ca.pem
private_key = $ca/identity_ca_key.pem
default_md = sha256
default_crl_days = 3650
policy = policy_any
unique_subject = no
copy_extensions = none
[ policy_any ]
commonName = supplied
organizationalUnitName = optional
organizationName = optional
[ participant ]
basicConstraints = critical, CA:FALSE
keyUsage = critical, digitalSignature, keyAgreement
[ v3_ca ]
basicConstraints = critical, CA:TRUE
keyUsage = critical, digitalSignature, keyCertSign, cRLSign
subjectKeyIdentifier = hash
EOF
newkey() { openssl genpkey -algorithm EC -pkeyopt ec_paramgen_curve:prime256v1 -out "$1" 2>/dev/null; }
for which in identity permissions; do
  if [ ! -f "$ca/${which}_ca.pem" ]; then
    newkey "$ca/${which}_ca_key.pem"
    label="Identity"
    [ "$which" = permissions ] && label="Permissions"
    openssl req -new -x509 -key "$ca/${which}_ca_key.pem" -out "$ca/${which}_ca.pem" \
      -days 3650 -subj "/O=Attractor/CN=Attractor $label CA" -config "$ca/openssl.cnf" \
      -extensions v3_ca 2>/dev/null
    echo "made the $which CA: $ca/${which}_ca.pem"
  fi
done
mkdir -p "$ca/issued"
[ -f "$ca/index.txt" ] || : >"$ca/index.txt"
[ -f "$ca/serial" ] || echo 1000 >"$ca/serial"
[ -f "$ca/crlnumber" ] || echo 1000 >"$ca/crlnumber"

sign() {  # sign XML P7S: S/MIME clear-signed by the permissions CA, as DDS Security expects
  openssl smime -sign -in "$1" -text -out "$2" -signer "$ca/permissions_ca.pem" \
    -inkey "$ca/permissions_ca_key.pem"
}

# ---- governance (made once) ---------------------------------------------------------------
if [ ! -f "$dir/governance.p7s" ]; then
  cat >"$dir/governance.xml" <<'EOF'
<?xml version="1.0" encoding="UTF-8"?>
<!-- Attractor's domain rules: only authenticated participants with signed permissions join;
     discovery, liveliness and every topic's data are encrypted (AES-GCM: also authenticated);
     every topic is read- and write-access controlled (the permissions say who may what). -->
<dds xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance"
     xsi:noNamespaceSchemaLocation="http://www.omg.org/spec/DDS-SECURITY/20170901/omg_shared_ca_governance.xsd">
  <domain_access_rules>
    <domain_rule>
      <domains><id_range><min>0</min><max>230</max></id_range></domains>
      <allow_unauthenticated_participants>false</allow_unauthenticated_participants>
      <enable_join_access_control>true</enable_join_access_control>
      <discovery_protection_kind>ENCRYPT</discovery_protection_kind>
      <liveliness_protection_kind>ENCRYPT</liveliness_protection_kind>
      <rtps_protection_kind>NONE</rtps_protection_kind>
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
  sign "$dir/governance.xml" "$dir/governance.p7s"
  echo "made the signed governance: $dir/governance.p7s"
fi

# ---- revocations ----------------------------------------------------------------------------
# The CA's index (ca/index.txt, one line per certificate the CA ever signed: status V valid,
# R revoked, E expired; the serial; the subject) is the record of every issue of a name; each
# signed certificate stays in ca/issued/SERIAL.pem.
serials_of() {  # the serials of NAME's certificates still valid in the index
  awk -F'\t' -v cn="/CN=$1" '$1 == "V" {
    s = $6; n = length(cn)
    if (substr(s, length(s) - n + 1) == cn || index(s, cn "/") > 0) print $4
  }' "$ca/index.txt"
}
revoke_serial() {  # revoke_serial SERIAL WHY
  local cert="$ca/issued/$1.pem"
  [ -f "$cert" ] || die "$2: the CA's index lists certificate $1 but $cert is missing"
  openssl ca -config "$ca/openssl.cnf" -revoke "$cert" 2>/dev/null ||
    die "$2: openssl ca -revoke $cert failed"
}
for name in "${revoke[@]}"; do
  mapfile -t serials < <(serials_of "$name")
  if [ ${#serials[@]} -eq 0 ]; then
    if grep -q "/CN=$name\(/\|\$\)" "$ca/index.txt" 2>/dev/null; then
      echo "make-identities.sh: --revoke $name: every certificate of $name is already revoked or expired"
      continue
    fi
    echo "make-identities.sh: --revoke $name: the CA in $ca never issued a certificate to $name (nothing revoked)" >&2
    exit 2
  fi
  for serial in "${serials[@]}"; do revoke_serial "$serial" "--revoke $name"; done
  echo "revoked $name: ${#serials[@]} certificate(s), serial(s) ${serials[*]}"
done

# ---- participants -------------------------------------------------------------------------
rule() {  # rule publish|subscribe TOPIC PARTITION...
  local kind="$1" topic="$2"
  shift 2
  echo "        <$kind>"
  echo "          <topics><topic>$topic</topic></topics>"
  echo "          <partitions>"
  for p in "$@"; do echo "            <partition>$p</partition>"; done
  echo "          </partitions>"
  echo "        </$kind>"
}

for entry in "${participants[@]}"; do
  read -r role name skills <<<"$entry"
  out="$dir/$name"
  rm -rf "$out"
  mkdir -p "$out"
  # Identity: a P-256 key and a certificate from the identity CA.
  newkey "$out/identity_key.pem"
  mapfile -t superseded < <(serials_of "$name")
  serial="$(cat "$ca/serial")"
  openssl req -new -key "$out/identity_key.pem" -out "$out/identity.csr" \
    -subj "/O=Attractor/OU=issue-$serial/CN=$name" 2>/dev/null
  openssl ca -batch -config "$ca/openssl.cnf" -extensions participant -notext \
    -startdate "$(stamp "$start_epoch")" -enddate "$(stamp "$end_epoch")" \
    -in "$out/identity.csr" -out "$out/identity.pem" 2>/dev/null ||
    die "$name: openssl ca could not sign the identity"
  rm -f "$out/identity.csr"
  subject="CN=$name,OU=issue-$serial,O=Attractor"
  # The certificates this one replaces: revoked, so that the old grant cannot be used.
  for old in "${superseded[@]}"; do revoke_serial "$old" "$name"; done
  [ ${#superseded[@]} -eq 0 ] ||
    echo "revoked $name's superseded certificate(s), serial(s) ${superseded[*]}"

  granted=()
  if [ "$skills" != "-" ]; then IFS=',' read -r -a granted <<<"$skills"; fi
  shown=""
  [ "$skills" != "-" ] && shown=" ($skills)"
  {
    echo '<?xml version="1.0" encoding="UTF-8"?>'
    echo '<dds xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance"'
    echo '     xsi:noNamespaceSchemaLocation="http://www.omg.org/spec/DDS-SECURITY/20170901/omg_shared_ca_permissions.xsd">'
    echo '  <permissions>'
    echo "    <grant name=\"${role}_$name\">"
    echo "      <subject_name>$subject</subject_name>"
    echo "      <validity><not_before>$(iso "$start_epoch")</not_before><not_after>$(iso "$end_epoch")</not_after></validity>"
    echo '      <allow_rule>'
    echo '        <domains><id_range><min>0</min><max>230</max></id_range></domains>'
    case "$role" in
      daemon)
        rule subscribe attractor_batches 'attractor/batch/*'
        rule subscribe attractor_admin_requests 'attractor/admin/*'
        rule publish attractor_batch_acks 'attractor/ack/*'
        rule publish attractor_models 'attractor/model/*'
        rule publish attractor_admin_replies 'attractor/reply/*'
        rule publish attractor_status attractor/status
        rule subscribe attractor_status attractor/status
        ;;
      robot)
        parts=()
        for s in "${granted[@]}"; do parts+=("attractor/batch/$name/$s"); done
        rule publish attractor_batches "${parts[@]}"
        rule subscribe attractor_batch_acks "attractor/ack/$name"
        rule subscribe attractor_status attractor/status
        ;;
      controller)
        parts=()
        for s in "${granted[@]}"; do parts+=("attractor/model/$s"); done
        rule subscribe attractor_models "${parts[@]}"
        rule subscribe attractor_status attractor/status
        ;;
      operator)
        rule publish attractor_admin_requests "attractor/admin/rw/$name" "attractor/admin/ro/$name"
        rule subscribe attractor_admin_replies "attractor/reply/$name"
        rule subscribe attractor_models 'attractor/model/*'
        rule subscribe attractor_status attractor/status
        ;;
      bench)
        rule publish attractor_batches 'attractor/batch/*'
        rule subscribe attractor_batch_acks 'attractor/ack/*'
        rule subscribe attractor_models 'attractor/model/*'
        rule publish attractor_admin_requests 'attractor/admin/*'
        rule subscribe attractor_admin_replies 'attractor/reply/*'
        rule subscribe attractor_status attractor/status
        ;;
      viewer)
        rule publish attractor_admin_requests "attractor/admin/ro/$name"
        rule subscribe attractor_admin_replies "attractor/reply/$name"
        rule subscribe attractor_models 'attractor/model/*'
        rule subscribe attractor_status attractor/status
        ;;
    esac
    echo '      </allow_rule>'
    echo '      <default>DENY</default>'
    echo '    </grant>'
    echo '  </permissions>'
    echo '</dds>'
  } >"$out/permissions.xml"
  sign "$out/permissions.xml" "$out/permissions.p7s"

  {
    echo '<?xml version="1.0" encoding="UTF-8"?>'
    echo "<!-- Attractor participant \"$name\" ($role), made by deploy/security/make-identities.sh."
    echo "     Use: CYCLONEDDS_URI=file://$out/cyclonedds.xml (or --identity $out). -->"
    echo '<CycloneDDS xmlns="https://cdds.io/config">'
    echo '  <Domain id="any">'
    echo '    <General>'
    echo "      <Interfaces><NetworkInterface name=\"$interface\"/></Interfaces>"
    if [ "$interface" = "lo" ]; then echo '      <AllowMulticast>false</AllowMulticast>'; fi
    echo '    </General>'
    echo '    <Discovery>'
    echo '      <ParticipantIndex>auto</ParticipantIndex>'
    echo '      <MaxAutoParticipantIndex>100</MaxAutoParticipantIndex>'
    if [ ${#peers[@]} -gt 0 ]; then
      echo '      <Peers>'
      for p in "${peers[@]}"; do echo "        <Peer address=\"$p\"/>"; done
      echo '      </Peers>'
    fi
    echo '      <LeaseDuration>3s</LeaseDuration>'
    echo '    </Discovery>'
    echo '    <Security>'
    echo '      <Authentication>'
    echo "        <Library path=\"$plugins/libdds_security_auth.so\" initFunction=\"init_authentication\" finalizeFunction=\"finalize_authentication\"/>"
    echo "        <IdentityCA>file:$ca/identity_ca.pem</IdentityCA>"
    echo "        <IdentityCertificate>file:$out/identity.pem</IdentityCertificate>"
    echo "        <PrivateKey>file:$out/identity_key.pem</PrivateKey>"
    echo "        <CRL>file:$ca/crl.pem</CRL>"
    echo '      </Authentication>'
    echo '      <AccessControl>'
    echo "        <Library path=\"$plugins/libdds_security_ac.so\" initFunction=\"init_access_control\" finalizeFunction=\"finalize_access_control\"/>"
    echo "        <PermissionsCA>file:$ca/permissions_ca.pem</PermissionsCA>"
    echo "        <Governance>file:$dir/governance.p7s</Governance>"
    echo "        <Permissions>file:$out/permissions.p7s</Permissions>"
    echo '      </AccessControl>'
    echo '      <Cryptographic>'
    echo "        <Library path=\"$plugins/libdds_security_crypto.so\" initFunction=\"init_crypto\" finalizeFunction=\"finalize_crypto\"/>"
    echo '      </Cryptographic>'
    echo '    </Security>'
    echo '  </Domain>'
    echo '</CycloneDDS>'
  } >"$out/cyclonedds.xml"
  echo "$role" >"$out/role"
  chmod 644 "$out/identity.pem" "$out/permissions.p7s" "$out/permissions.xml" \
    "$out/cyclonedds.xml" "$out/role"
  chmod 755 "$out"
  echo "made $role $name$shown: $out/cyclonedds.xml (valid until $(iso "$end_epoch") UTC)"
done
openssl ca -config "$ca/openssl.cnf" -gencrl -out "$ca/crl.pem" 2>/dev/null ||
  die "openssl ca -gencrl failed"
chmod 755 "$dir" "$ca"
chmod 644 "$ca/identity_ca.pem" "$ca/permissions_ca.pem" "$ca/crl.pem" "$dir/governance.p7s" \
  "$dir/governance.xml"
