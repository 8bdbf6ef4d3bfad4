#pragma once
/// @file security.hpp
/// Which DDS profile a process runs under, and its credentials checked before they are used.
///
/// Cyclone DDS reads its configuration, the DDS Security settings included, from
/// CYCLONEDDS_URI: a comma-separated list of file URIs ("file:///path.xml", "file:path.xml")
/// and inline XML fragments. A configuration with a <Security> element (parsed as XML: one in
/// a comment does not count) asks for the secured profile (made by
/// deploy/security/make-identities.sh: authentication, access control, encryption); one
/// without is the plain profile (deploy/cyclonedds-loopback.xml: local development only).
/// What a participant really runs is asked of Cyclone once it exists (RunsSecured): a
/// configuration that asks for security and does not get it (e.g. its <Security> is in a
/// <Domain> of another id) stops the program, and so does the plain profile wherever security
/// is required (RequireSecurity, ATTRACTOR_REQUIRE_SECURITY=1, --identity).
///
/// Cyclone reports a credential it refuses with a return code and a line in its own log; this
/// file checks the same credentials first (files readable, certificate signed by the identity
/// CA, not expired, not revoked by the CRL, permissions valid now) to say in one line which
/// and why.

#include <dds/dds.h>

#include <optional>
#include <stdexcept>
#include <string>

#include "attractor/dds/error.hpp"

namespace attractor::dds {

/// Credentials that cannot be used; what() is one line naming the file, the fact and the fix.
class CredentialError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// An entity (topic, writer, reader) the identity's permissions do not allow; what() is one
/// line naming the identity, what it tried and how to get the grant.
class PermissionError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// Returns make() (which creates a DDS entity); a DDS Security refusal of it
/// (DDS_RETCODE_NOT_ALLOWED_BY_SECURITY) becomes PermissionError(explain()).
template <typename Make, typename Explain>
auto CreateOrExplain(Make make, Explain explain) {
  try {
    return make();
  } catch (const DdsError& e) {
    if (e.code() == DDS_RETCODE_NOT_ALLOWED_BY_SECURITY) throw PermissionError(explain());
    throw;
  }
}

/// What CYCLONEDDS_URI selects.
struct SecurityProfile {
  bool secured = false;
  std::string name;                  ///< The identity's CN ("" when plain).
  std::string identity_certificate;  ///< Paths from the configuration ("" when not a file).
  std::string identity_ca;
  std::string private_key;
  std::string permissions_ca;
  std::string governance;
  std::string permissions;
  std::string crl;
  std::string not_after;  ///< The permissions' end of validity (UTC), "" if unknown.
  std::string source;     ///< CYCLONEDDS_URI, or "(unset)".

  /// One line for a program's start, e.g.
  ///   "DDS profile: secured, as r1 (permissions valid until 2027-12-17T06:24:35 UTC)"
  ///   "DDS profile: plain (no authentication, no encryption, no access control: ...)".
  std::string Describe() const;
  /// Describe() as a program says it at start: the plain profile is a warning
  /// ("warning: DDS profile: plain (...)").
  std::string StartLine() const { return (secured ? "" : "warning: ") + Describe(); }
  /// The participant name used in partitions that carry one (admin requests): the CN, or
  /// "local" in the plain profile.
  std::string PartitionName() const;
};

/// Reads CYCLONEDDS_URI (the files it names) into a SecurityProfile; throws CredentialError
/// when a file it names cannot be read. Does not check the credentials (CheckCredentials).
SecurityProfile ReadSecurityProfile();

/// For a secured profile: every credential file readable, the private key readable by its owner
/// alone (as ssh demands of its keys), the identity certificate signed by the identity CA,
/// within its validity and not revoked (CRL), the permissions within their validity. Throws
/// CredentialError saying which and why; does nothing for the plain profile.
void CheckCredentials(const SecurityProfile& profile);

/// What a silent peer may mean under this profile, for "no answer" messages: a secured daemon
/// does not match a participant without credentials, nor one of another CA.
std::string NoAnswerHint(const SecurityProfile& profile);

/// `--identity DIR/NAME`: sets CYCLONEDDS_URI to file://DIR/NAME/cyclonedds.xml (absolute), and
/// requires security (RequireSecurity): an identity that does not end up secured stops the
/// program. Throws CredentialError when that file does not exist. Call before the first
/// participant.
void UseIdentity(const std::string& dir);

/// From now on every participant of this process must run DDS Security: one that does not
/// (the plain profile, or a configuration Cyclone does not run secured) is refused with
/// CredentialError naming `reason` (e.g. "--require-security"). Also demanded by the
/// environment variable ATTRACTOR_REQUIRE_SECURITY=1 (for every Attractor program).
void RequireSecurity(std::string reason);
/// Why security is required ("" when it is not): RequireSecurity's reason, else
/// "ATTRACTOR_REQUIRE_SECURITY=1" when that is set.
std::string SecurityRequirement();

/// Whether `participant` runs DDS Security with access control, asked of Cyclone (not read
/// from the configuration): such a participant cannot create a topic that no permissions
/// grant (NOT_ALLOWED_BY_SECURITY); a plain one can.
bool RunsSecured(dds_entity_t participant);

/// The help text of the --require-security flag, shared by the programs.
inline constexpr const char* kRequireSecurityHelp =
    "refuse to run without DDS Security: stop when the configuration (CYCLONEDDS_URI or "
    "--identity) does not make this process secured (also ATTRACTOR_REQUIRE_SECURITY=1)";

/// The help text of the --identity flag, shared by the programs.
inline constexpr const char* kIdentityHelp =
    "run as the DDS Security identity in DIR (made by deploy/security/make-identities.sh; the "
    "same as CYCLONEDDS_URI=file://DIR/cyclonedds.xml)";

}  // namespace attractor::dds
