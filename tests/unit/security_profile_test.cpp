// dds/security.hpp and the partition table of dds/qos.hpp: which profile CYCLONEDDS_URI
// selects, and the one-line reasons for credentials that cannot be used (identities made with
// deploy/security/make-identities.sh into a temporary folder).
#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <sys/wait.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <sstream>
#include <string>
#include <utility>

#include "attractor/dds/admin_verbs.hpp"
#include "attractor/dds/qos.hpp"
#include "attractor/dds/security.hpp"
#include "exception_message.hpp"

namespace attractor::dds {
namespace {

using ::testing::HasSubstr;
namespace fs = std::filesystem;

const std::string kScript = ATTRACTOR_SOURCE_DIR "/deploy/security/make-identities.sh";

class SecurityProfileTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new std::string(
        (fs::temp_directory_path() / ("attractor-profile-" + std::to_string(getpid()))).string());
    const std::string log = *dir_ + ".log";
    ASSERT_EQ(std::system((kScript + " " + *dir_ + "/a --robot r1:alpha --viewer v1 > " + log +
                           " 2>&1 && " + kScript + " " + *dir_ + "/b --robot r1:alpha >> " + log +
                           " 2>&1")
                              .c_str()),
              0);
  }
  static void TearDownTestSuite() { fs::remove_all(*dir_); }
  void TearDown() override { unsetenv("CYCLONEDDS_URI"); }

  static void Use(const std::string& uri) { setenv("CYCLONEDDS_URI", uri.c_str(), 1); }
  static std::string* dir_;
};
std::string* SecurityProfileTest::dir_ = nullptr;

TEST_F(SecurityProfileTest, PlainWhenUnsetOrWithoutSecurity) {
  unsetenv("CYCLONEDDS_URI");
  EXPECT_FALSE(ReadSecurityProfile().secured);
  EXPECT_EQ(ReadSecurityProfile().PartitionName(), "local");
  Use("file://" ATTRACTOR_DDS_LOOPBACK_CONFIG);
  const SecurityProfile plain = ReadSecurityProfile();
  EXPECT_FALSE(plain.secured);
  EXPECT_THAT(plain.Describe(), HasSubstr("DDS profile: plain"));
  EXPECT_NO_THROW(CheckCredentials(plain));
  EXPECT_THAT(NoAnswerHint(plain), HasSubstr("--identity"));
  Use("<CycloneDDS><Domain id=\"any\"/></CycloneDDS>");  // inline XML
  EXPECT_FALSE(ReadSecurityProfile().secured);
}

// The configuration is read as XML: a <Security> element in a comment (or in text) asks for
// nothing; one in an inline fragment does.
TEST_F(SecurityProfileTest, ASecurityElementInACommentIsNotSecurity) {
  Use("<CycloneDDS><Domain id=\"any\"><!-- <Security><Authentication><IdentityCertificate>"
      "file:/x.pem</IdentityCertificate></Authentication></Security> --></Domain></CycloneDDS>");
  EXPECT_FALSE(ReadSecurityProfile().secured);
  Use("<CycloneDDS><Domain id=\"any\"><General/></Domain></CycloneDDS>,"
      "<CycloneDDS><Domain id=\"any\"><Security><Authentication><IdentityCertificate>"
      "file:/nowhere/identity.pem</IdentityCertificate></Authentication></Security></Domain>"
      "</CycloneDDS>");
  const SecurityProfile p = ReadSecurityProfile();
  EXPECT_TRUE(p.secured);
  EXPECT_EQ(p.identity_certificate, "/nowhere/identity.pem");
}

// --revoke NAME revokes every certificate the CA ever issued to NAME, and re-issuing NAME
// revokes the one it replaces (the CA's index keeps them all).
TEST_F(SecurityProfileTest, RevocationCoversEveryCertificateOfAName) {
  const std::string dir = *dir_ + "/revocation";
  const auto serials = [&] {
    const std::string out = dir + "/crl.txt";
    EXPECT_EQ(std::system(("openssl crl -in " + dir +
                           "/ca/crl.pem -noout -text | grep -c "
                           "'Serial Number' >" +
                           out + " 2>/dev/null || true")
                              .c_str()),
              0);
    std::ifstream in(out);
    int n = 0;
    in >> n;
    return n;
  };
  ASSERT_EQ(std::system((kScript + " " + dir + " --robot r9:a,b >/dev/null").c_str()), 0);
  EXPECT_EQ(serials(), 0);
  ASSERT_EQ(std::system((kScript + " " + dir + " --robot r9:a >/dev/null").c_str()), 0);
  EXPECT_EQ(serials(), 1) << "the superseded certificate";
  ASSERT_EQ(std::system((kScript + " " + dir + " --revoke r9 >/dev/null").c_str()), 0);
  EXPECT_EQ(serials(), 2) << "both of r9's certificates";
  // Its subject names the issue, so permissions of the first never fit the second.
  std::ifstream perms(dir + "/r9/permissions.xml");
  std::stringstream text;
  text << perms.rdbuf();
  EXPECT_THAT(text.str(), HasSubstr("<subject_name>CN=r9,OU=issue-"));
}

TEST_F(SecurityProfileTest, SecuredNamesTheIdentity) {
  UseIdentity(*dir_ + "/a/r1");
  const SecurityProfile p = ReadSecurityProfile();
  EXPECT_TRUE(p.secured);
  EXPECT_EQ(p.name, "r1");
  EXPECT_EQ(p.PartitionName(), "r1");
  EXPECT_FALSE(p.not_after.empty());
  EXPECT_THAT(p.Describe(), HasSubstr("DDS profile: secured, as r1"));
  EXPECT_NO_THROW(CheckCredentials(p));
}

TEST_F(SecurityProfileTest, RefusalsNameTheFileAndTheReason) {
  // --identity of a folder without a configuration.
  EXPECT_THAT(testing::MessageOf<CredentialError>([&] { UseIdentity(*dir_ + "/a"); }),
              HasSubstr("no cyclonedds.xml in it"));
  // CYCLONEDDS_URI naming a file that is not there.
  Use("file://" + *dir_ + "/missing.xml");
  EXPECT_THAT(testing::MessageOf<CredentialError>([] { ReadSecurityProfile(); }),
              HasSubstr("no such file"));
  // A certificate of another CA than the configuration's.
  UseIdentity(*dir_ + "/a/r1");
  SecurityProfile p = ReadSecurityProfile();
  p.identity_certificate = *dir_ + "/b/r1/identity.pem";
  EXPECT_THAT(testing::MessageOf<CredentialError>([&] { CheckCredentials(p); }),
              HasSubstr("is not accepted by the identity CA"));
  // A key file that cannot be read.
  p = ReadSecurityProfile();
  p.private_key = *dir_ + "/a/r1/no-key.pem";
  EXPECT_THAT(testing::MessageOf<CredentialError>([&] { CheckCredentials(p); }),
              HasSubstr("the private key (PrivateKey)"));
  // Permissions without a readable validity.
  const std::string broken = *dir_ + "/broken-permissions.p7s";
  std::ofstream(broken) << "<permissions/>";
  p = ReadSecurityProfile();
  p.permissions = broken;
  EXPECT_THAT(testing::MessageOf<CredentialError>([&] { CheckCredentials(p); }),
              HasSubstr("have no readable validity"));
}

// make-identities.sh refuses what it cannot make, exit 2, naming the option and the rule.
TEST_F(SecurityProfileTest, MakeIdentitiesRefusesBadArguments) {
  const std::pair<std::string, std::string> cases[] = {
      {"--robot r1", "--robot \"r1\": must be NAME:SKILL"},
      {"--robot r1:", "grants no skill"},
      {"--robot 'r 1:alpha'", "a name must have 1..64 characters of [A-Za-z0-9_.-]"},
      {"--controller c1:'al*pha'", "skill \"al*pha\" must have"},
      {"--days abc --viewer v9", "--days \"abc\": must be a whole number"},
      {"--valid-until tomorrow --viewer v9", "must be YYYY-MM-DDTHH:MM:SS"},
      {"--frobnicate x", "unknown option \"--frobnicate\""},
      {"--revoke nobody", "the CA in " + *dir_ + "/a/ca never issued a certificate to nobody"},
      {"", "nothing to make"}};
  for (const auto& [args, message] : cases) {
    const std::string out = *dir_ + "/refusal.log";
    const int status =
        std::system((kScript + " " + *dir_ + "/a " + args + " > " + out + " 2>&1").c_str());
    std::ifstream in(out);
    const std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    EXPECT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 2) << args << ": " << text;
    EXPECT_THAT(text, HasSubstr(message)) << args;
  }
}

TEST(PartitionsTest, GrantsRideOnPartitions) {
  EXPECT_EQ(BatchPartition("r1", "alpha"), "attractor/batch/r1/alpha");
  EXPECT_EQ(ModelPartition("alpha"), "attractor/model/alpha");
  EXPECT_EQ(AdminPartition(true, "op1"), "attractor/admin/rw/op1");
  EXPECT_EQ(AdminPartition(false, "v1"), "attractor/admin/ro/v1");
  for (auto verb : {attractor_msg_ADMIN_VERB_STATUS, attractor_msg_ADMIN_VERB_LIST_SKILLS,
                    attractor_msg_ADMIN_VERB_LIST_VERSIONS, attractor_msg_ADMIN_VERB_SHOW,
                    attractor_msg_ADMIN_VERB_EXPORT}) {
    EXPECT_FALSE(AdminVerbWrites(verb)) << verb;
  }
  for (auto verb : {attractor_msg_ADMIN_VERB_PIN, attractor_msg_ADMIN_VERB_UNPIN,
                    attractor_msg_ADMIN_VERB_ROLLBACK, attractor_msg_ADMIN_VERB_IMPORT,
                    attractor_msg_ADMIN_VERB_REFIT, attractor_msg_ADMIN_VERB_DELETE,
                    attractor_msg_ADMIN_VERB_ANNOTATE, static_cast<attractor_msg_AdminVerb>(99)}) {
    EXPECT_TRUE(AdminVerbWrites(verb)) << verb;
  }
}

}  // namespace
}  // namespace attractor::dds
