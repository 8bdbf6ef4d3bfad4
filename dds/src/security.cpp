#include "attractor/dds/security.hpp"

#include <attractor.h>
#include <openssl/bio.h>
#include <openssl/pem.h>
#include <openssl/x509.h>
#include <openssl/x509_vfy.h>
#include <sys/stat.h>
#include <tinyxml2.h>

#include <cstdlib>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <memory>
#include <mutex>
#include <sstream>
#include <string_view>
#include <utility>
#include <vector>

namespace attractor::dds {
namespace {

namespace fs = std::filesystem;

std::string Trim(std::string s) {
  const auto first = s.find_first_not_of(" \t\r\n");
  if (first == std::string::npos) return "";
  const auto last = s.find_last_not_of(" \t\r\n");
  return s.substr(first, last - first + 1);
}

// "file:/a", "file:///a", "file://a" -> the path; anything else (e.g. "data:,...") -> "".
std::string FilePath(const std::string& uri) {
  constexpr std::string_view kFile = "file:";
  if (uri.rfind(kFile, 0) != 0) return "";
  std::string path = uri.substr(kFile.size());
  // "file:///a" and "file://a" both drop the "//" (an empty or a relative authority).
  if (path.rfind("//", 0) == 0) path = path.substr(2);
  return path;
}

std::string ReadText(const std::string& path, const std::string& what) {
  std::ifstream in(path, std::ios::binary);
  if (!in) {
    throw CredentialError(what + " \"" + path + "\" cannot be read (" +
                          (fs::exists(path) ? "no permission to read it" : "no such file") + ")");
  }
  std::ostringstream text;
  text << in.rdbuf();
  return text.str();
}

// The text of the first <tag>...</tag> in `xml`, trimmed; "" when absent. For the signed
// permissions document only (its validity); configurations are parsed as XML (SecurityOf).
std::string Element(const std::string& xml, const std::string& tag) {
  const std::string open = "<" + tag + ">";
  const std::string close = "</" + tag + ">";
  const auto begin = xml.find(open);
  if (begin == std::string::npos) return "";
  const auto start = begin + open.size();
  const auto end = xml.find(close, start);
  if (end == std::string::npos) return "";
  return Trim(xml.substr(start, end - start));
}

std::string Time(const ASN1_TIME* t) {
  std::unique_ptr<BIO, decltype(&BIO_free)> bio(BIO_new(BIO_s_mem()), BIO_free);
  if (!bio || ASN1_TIME_print(bio.get(), t) != 1) return "(unknown time)";
  char* data = nullptr;
  const long n = BIO_get_mem_data(bio.get(), &data);
  return std::string(data, static_cast<std::size_t>(n));
}

// The first <Security> element of a Cyclone configuration document, searched in every element
// (comments and processing instructions are not elements); nullptr when there is none.
const tinyxml2::XMLElement* FindSecurity(const tinyxml2::XMLElement* element) {
  for (; element != nullptr; element = element->NextSiblingElement()) {
    if (std::string_view(element->Name()) == "Security") return element;
    if (const auto* found = FindSecurity(element->FirstChildElement())) return found;
  }
  return nullptr;
}

// The trimmed text of the first descendant element `name` of `parent`; "" when absent.
std::string TextOf(const tinyxml2::XMLElement* parent, std::string_view name) {
  for (const auto* e = parent->FirstChildElement(); e != nullptr; e = e->NextSiblingElement()) {
    if (std::string_view(e->Name()) == name)
      return Trim(e->GetText() != nullptr ? e->GetText() : "");
    if (std::string text = TextOf(e, name); !text.empty()) return text;
  }
  return "";
}

// The security settings of one configuration document, into `p`; false when it has none. A
// document that is not well-formed XML has none here (Cyclone refuses it at start anyway).
bool SecurityOf(const std::string& xml, SecurityProfile& p) {
  tinyxml2::XMLDocument doc;
  if (doc.Parse(xml.c_str(), xml.size()) != tinyxml2::XML_SUCCESS) return false;
  const tinyxml2::XMLElement* security = FindSecurity(doc.FirstChildElement());
  if (security == nullptr) return false;
  p.identity_certificate = FilePath(TextOf(security, "IdentityCertificate"));
  p.identity_ca = FilePath(TextOf(security, "IdentityCA"));
  p.private_key = FilePath(TextOf(security, "PrivateKey"));
  p.permissions_ca = FilePath(TextOf(security, "PermissionsCA"));
  p.governance = FilePath(TextOf(security, "Governance"));
  p.permissions = FilePath(TextOf(security, "Permissions"));
  p.crl = FilePath(TextOf(security, "CRL"));
  return true;
}

using X509Ptr = std::unique_ptr<X509, decltype(&X509_free)>;

X509Ptr LoadCertificate(const std::string& path, const std::string& what) {
  ReadText(path, what);  // readable?
  std::unique_ptr<BIO, decltype(&BIO_free)> bio(BIO_new_file(path.c_str(), "r"), BIO_free);
  X509Ptr cert(bio ? PEM_read_bio_X509(bio.get(), nullptr, nullptr, nullptr) : nullptr, X509_free);
  if (!cert) throw CredentialError(what + " \"" + path + "\" is not a PEM certificate");
  return cert;
}

// "YYYY-MM-DDTHH:MM:SS" (UTC) -> seconds since the epoch; nullopt when malformed.
std::optional<std::time_t> ParseIso(const std::string& s) {
  std::tm tm{};
  std::istringstream in(s);
  in >> std::get_time(&tm, "%Y-%m-%dT%H:%M:%S");
  if (in.fail()) return std::nullopt;
  return timegm(&tm);
}

}  // namespace

std::string SecurityProfile::Describe() const {
  if (!secured) {
    return "DDS profile: plain (no authentication, no encryption, no access control: for local "
           "development only; CYCLONEDDS_URI " +
           source + ")";
  }
  return "DDS profile: secured, as " + (name.empty() ? std::string("(unknown name)") : name) +
         (not_after.empty() ? std::string() : " (permissions valid until " + not_after + " UTC)") +
         "; CYCLONEDDS_URI " + source;
}

std::string SecurityProfile::PartitionName() const { return secured ? name : "local"; }

SecurityProfile ReadSecurityProfile() {
  SecurityProfile p;
  const char* env = std::getenv("CYCLONEDDS_URI");
  p.source = env != nullptr && *env != '\0' ? std::string(env) : std::string("(unset)");
  if (env == nullptr || *env == '\0') return p;
  // Each source is one XML document (a file, or an inline fragment); the first with a
  // <Security> element (not one inside a comment) gives the credentials.
  std::vector<std::string> documents;
  const std::string uri = Trim(env);
  if (uri.rfind('<', 0) == 0) {
    documents.push_back(uri);  // inline XML (it may hold commas)
  } else {
    std::istringstream items(uri);
    std::string item;
    while (std::getline(items, item, ',')) {
      item = Trim(item);
      if (item.empty()) continue;
      if (item.rfind('<', 0) == 0) {
        documents.push_back(item);
      } else {
        const std::string path = FilePath(item).empty() ? item : FilePath(item);
        documents.push_back(ReadText(path, "CYCLONEDDS_URI names a configuration file:"));
      }
    }
  }
  for (const std::string& xml : documents) {
    if (SecurityOf(xml, p)) {
      p.secured = true;
      break;
    }
  }
  if (!p.secured) return p;
  if (!p.identity_certificate.empty()) {
    try {
      X509Ptr cert = LoadCertificate(p.identity_certificate, "the identity certificate");
      char cn[256] = {0};
      if (X509_NAME_get_text_by_NID(X509_get_subject_name(cert.get()), NID_commonName, cn,
                                    sizeof cn) > 0) {
        p.name = cn;
      }
    } catch (const CredentialError&) {
      // Reported by CheckCredentials with the reason.
    }
  }
  if (!p.permissions.empty()) {
    std::ifstream in(p.permissions, std::ios::binary);
    if (in) {
      std::ostringstream text;
      text << in.rdbuf();
      p.not_after = Element(text.str(), "not_after");
    }
  }
  return p;
}

void CheckCredentials(const SecurityProfile& profile) {
  if (!profile.secured) return;
  const std::string fix = ": make new credentials with deploy/security/make-identities.sh";
  const std::pair<const std::string*, const char*> files[] = {
      {&profile.identity_ca, "the identity CA (IdentityCA)"},
      {&profile.identity_certificate, "the identity certificate (IdentityCertificate)"},
      {&profile.private_key, "the private key (PrivateKey)"},
      {&profile.permissions_ca, "the permissions CA (PermissionsCA)"},
      {&profile.governance, "the governance (Governance)"},
      {&profile.permissions, "the permissions (Permissions)"},
      {&profile.crl, "the revocation list (CRL)"}};
  for (const auto& [path, what] : files) {
    if (!path->empty()) ReadText(*path, std::string(what));
  }
  if (struct stat st{}; !profile.private_key.empty() &&
                        stat(profile.private_key.c_str(), &st) == 0 &&
                        (st.st_mode & (S_IRWXG | S_IRWXO)) != 0) {
    char mode[8];
    std::snprintf(mode, sizeof mode, "%04o", static_cast<unsigned>(st.st_mode & 07777));
    throw CredentialError("the private key (PrivateKey) \"" + profile.private_key +
                          "\" may be read or changed by other users (mode " + mode +
                          "): only its owner may have access to it, as ssh demands of its keys "
                          "(chmod 600 " +
                          profile.private_key + ")");
  }
  if (profile.identity_certificate.empty() || profile.identity_ca.empty()) return;

  X509Ptr cert = LoadCertificate(profile.identity_certificate, "the identity certificate");
  X509Ptr ca = LoadCertificate(profile.identity_ca, "the identity CA");
  std::unique_ptr<X509_STORE, decltype(&X509_STORE_free)> store(X509_STORE_new(), X509_STORE_free);
  std::unique_ptr<X509_STORE_CTX, decltype(&X509_STORE_CTX_free)> ctx(X509_STORE_CTX_new(),
                                                                      X509_STORE_CTX_free);
  if (!store || !ctx || X509_STORE_add_cert(store.get(), ca.get()) != 1) {
    throw CredentialError("cannot check the identity certificate (OpenSSL out of memory)");
  }
  if (!profile.crl.empty()) {
    std::unique_ptr<BIO, decltype(&BIO_free)> bio(BIO_new_file(profile.crl.c_str(), "r"), BIO_free);
    std::unique_ptr<X509_CRL, decltype(&X509_CRL_free)> crl(
        bio ? PEM_read_bio_X509_CRL(bio.get(), nullptr, nullptr, nullptr) : nullptr, X509_CRL_free);
    if (!crl) {
      throw CredentialError("the revocation list (CRL) \"" + profile.crl +
                            "\" is not a PEM certificate revocation list");
    }
    X509_STORE_add_crl(store.get(), crl.get());
    X509_STORE_set_flags(store.get(), X509_V_FLAG_CRL_CHECK);
  }
  X509_STORE_CTX_init(ctx.get(), store.get(), cert.get(), nullptr);
  if (X509_verify_cert(ctx.get()) != 1) {
    const int err = X509_STORE_CTX_get_error(ctx.get());
    const std::string who = "the identity certificate \"" + profile.identity_certificate + "\"" +
                            (profile.name.empty() ? "" : " (" + profile.name + ")");
    switch (err) {
      case X509_V_ERR_CERT_HAS_EXPIRED:
        throw CredentialError(who + " expired on " + Time(X509_get0_notAfter(cert.get())) + fix);
      case X509_V_ERR_CERT_NOT_YET_VALID:
        throw CredentialError(who + " is not valid before " +
                              Time(X509_get0_notBefore(cert.get())) +
                              " (check this machine's clock)");
      case X509_V_ERR_CERT_REVOKED:
        throw CredentialError(who + " is revoked by the identity CA's revocation list \"" +
                              profile.crl + "\"" + fix);
      default:
        throw CredentialError(who + " is not accepted by the identity CA \"" + profile.identity_ca +
                              "\": " + X509_verify_cert_error_string(err) + fix);
    }
  }
  if (!profile.permissions.empty()) {
    const std::string text = ReadText(profile.permissions, "the permissions (Permissions)");
    const std::string not_before = Element(text, "not_before");
    const std::string not_after = Element(text, "not_after");
    const auto from = ParseIso(not_before);
    const auto until = ParseIso(not_after);
    const std::time_t now = std::time(nullptr);
    const std::string who = "the permissions \"" + profile.permissions + "\"";
    if (!from || !until) {
      throw CredentialError(who + " have no readable validity (not_before \"" + not_before +
                            "\", not_after \"" + not_after + "\")" + fix);
    }
    if (now > *until) throw CredentialError(who + " expired on " + not_after + " UTC" + fix);
    if (now < *from) {
      throw CredentialError(who + " are not valid before " + not_before +
                            " UTC (check this machine's clock)");
    }
  }
}

std::string NoAnswerHint(const SecurityProfile& profile) {
  if (!profile.secured) {
    return "this process runs the plain DDS profile: a daemon running secured never matches it "
           "(give it an identity: --identity DIR/NAME)";
  }
  return "this process runs secured as " + profile.name +
         ": a daemon whose identity CA, permissions CA or governance differ never matches it";
}

namespace {
std::mutex requirement_mu;
std::string requirement;  // guarded by requirement_mu
}  // namespace

void RequireSecurity(std::string reason) {
  std::lock_guard lock(requirement_mu);
  if (requirement.empty()) requirement = std::move(reason);
}

std::string SecurityRequirement() {
  {
    std::lock_guard lock(requirement_mu);
    if (!requirement.empty()) return requirement;
  }
  const char* env = std::getenv("ATTRACTOR_REQUIRE_SECURITY");
  if (env != nullptr && std::string_view(env) != "" && std::string_view(env) != "0") {
    return "ATTRACTOR_REQUIRE_SECURITY=" + std::string(env);
  }
  return "";
}

bool RunsSecured(dds_entity_t participant) {
  // No permissions document grants this name; under access control Cyclone refuses it.
  const dds_entity_t topic = dds_create_topic(participant, &attractor_msg_DaemonStatus_desc,
                                              "attractor_security_probe", nullptr, nullptr);
  if (topic == DDS_RETCODE_NOT_ALLOWED_BY_SECURITY) return true;
  if (topic > 0) dds_delete(topic);
  return false;
}

void UseIdentity(const std::string& dir) {
  std::error_code ec;
  // DIR/NAME, or the identity's cyclonedds.xml itself.
  const fs::path given(dir);
  const fs::path config =
      fs::absolute(fs::is_regular_file(given, ec) && given.filename() == "cyclonedds.xml"
                       ? given
                       : given / "cyclonedds.xml",
                   ec);
  if (ec || !fs::is_regular_file(config)) {
    throw CredentialError("--identity \"" + dir + "\": no cyclonedds.xml in it (make one with " +
                          "deploy/security/make-identities.sh DIR --robot NAME:SKILL ...; " +
                          "--identity takes DIR/NAME or DIR/NAME/cyclonedds.xml)");
  }
  const std::string uri = "file://" + config.string();
  setenv("CYCLONEDDS_URI", uri.c_str(), 1);
  RequireSecurity("--identity " + dir + " was given");
}

}  // namespace attractor::dds
