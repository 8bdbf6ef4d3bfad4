// deploy/docker-compose.yml is valid for Debian's docker-compose 1.29 (`config -q`, offline: no
// Docker daemon needed) and has the services, network mode, DDS configuration and mounts the
// deployment relies on. Skips with a message when docker-compose is not installed
// (deploy/install-deps.sh installs it).

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <array>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>

namespace {

using ::testing::HasSubstr;
using ::testing::Not;

// deploy/ of the source tree, from the loopback configuration's path that CMake passes in.
std::string DeployDir() {
  return std::filesystem::path(ATTRACTOR_DDS_LOOPBACK_CONFIG).parent_path().string();
}
std::string ComposeFile() { return DeployDir() + "/docker-compose.yml"; }

struct ShellResult {
  int exit_code = -1;
  std::string output;  // stdout and stderr
};

// Runs a shell command; an absent binary is exit code 127.
ShellResult Shell(const std::string& command) {
  ShellResult r;
  FILE* pipe = popen((command + " 2>&1").c_str(), "r");
  if (pipe == nullptr) return r;
  std::array<char, 4096> buf{};
  std::size_t n = 0;
  while ((n = std::fread(buf.data(), 1, buf.size(), pipe)) > 0) r.output.append(buf.data(), n);
  const int status = pclose(pipe);
  r.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  return r;
}

// `text` with every line break and the indentation after it made one space: `config` folds a
// long string over several lines wherever its width runs out.
std::string Unfolded(const std::string& text) {
  std::string out;
  for (std::size_t i = 0; i < text.size(); ++i) {
    if (text[i] != '\n') {
      out += text[i];
      continue;
    }
    while (i + 1 < text.size() && text[i + 1] == ' ') ++i;
    out += ' ';
  }
  return out;
}

std::size_t Count(const std::string& text, const std::string& what) {
  std::size_t n = 0;
  for (std::size_t at = text.find(what); at != std::string::npos; at = text.find(what, at + 1)) {
    ++n;
  }
  return n;
}

// The environment variables of the compose file, unset so that the defaults apply.
const char* const kUnsetSettings =
    "env -u ATTRACTOR_IMAGE -u ATTRACTOR_DOMAIN -u ATTRACTOR_DATASETS -u ATTRACTOR_CSV "
    "-u ATTRACTOR_SKILL -u ATTRACTOR_BATCHES ";

class ComposeTest : public ::testing::Test {
 protected:
  void SetUp() override {
    if (Shell("command -v docker-compose").exit_code != 0) {
      GTEST_SKIP() << "docker-compose is not installed (deploy/install-deps.sh installs it): "
                      "deploy/docker-compose.yml not validated";
    }
  }
};

TEST_F(ComposeTest, ComposeFileValidates) {
  const ShellResult r =
      Shell(std::string(kUnsetSettings) + "docker-compose -f " + ComposeFile() + " config -q");
  EXPECT_EQ(r.exit_code, 0) << r.output;
  EXPECT_EQ(r.output, "") << "config -q prints nothing for a valid file";
}

TEST_F(ComposeTest, ValidatorRejectsKeysNewerThanCompose129) {
  // The check above can fail: docker-compose 1.29 refuses e.g. a top-level `name:`.
  const std::string path =
      ::testing::TempDir() + "compose_test_" + std::to_string(getpid()) + ".yml";
  std::ofstream(path) << "name: attractor\nservices:\n  a:\n    image: debian:12\n";
  const ShellResult r = Shell("docker-compose -f " + path + " config -q");
  std::filesystem::remove(path);
  EXPECT_NE(r.exit_code, 0);
  EXPECT_THAT(r.output, HasSubstr("'name' does not match"));
}

TEST_F(ComposeTest, ServicesNetworkAndDdsConfiguration) {
  const ShellResult services = Shell(std::string(kUnsetSettings) + "docker-compose -f " +
                                     ComposeFile() + " config --services");
  ASSERT_EQ(services.exit_code, 0) << services.output;
  EXPECT_EQ(services.output,
            "identities\npostgres\nattractord\nattractord-b\nrobot\ncontroller\nweb\nctl\n");

  const ShellResult r =
      Shell(std::string(kUnsetSettings) + "docker-compose -f " + ComposeFile() + " config");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const std::string& c = r.output;
  // Every service on the host's network with the shipped loopback configuration mounted in.
  EXPECT_EQ(Count(c, "network_mode: host"), 8u) << c;
  // ATTRACTOR_DOMAIN reaches every service, the CLI included (its flag and its environment).
  EXPECT_EQ(Count(c, "ATTRACTOR_DOMAIN: '0'\n"), 8u) << c;
  EXPECT_THAT(c, HasSubstr("entrypoint:\n    - attractorctl\n    - --domain\n    - '0'\n"));
  // Secured: each service runs as its own identity, made once by the identities service into
  // a volume mounted at the same path everywhere.
  for (const char* name :
       {"attractord-a", "attractord-b", "compose-robot", "compose-controller", "operator"}) {
    EXPECT_THAT(
        c, HasSubstr(std::string("CYCLONEDDS_URI: file:///security/") + name + "/cyclonedds.xml"));
  }
  EXPECT_THAT(Unfolded(c), HasSubstr("make-identities.sh /security --daemon attractord-a "
                                     "--daemon attractord-b --robot compose-robot:angle "
                                     "--controller compose-controller:angle --operator operator "
                                     "--viewer healthcheck --viewer web"));
  // The web console: a viewer's, on loopback, started once attractord is healthy.
  EXPECT_THAT(c, HasSubstr("- attractor-web\n    - --listen\n    - 127.0.0.1:8080\n    - "
                           "--identity\n    - /security/web\n"));
  // The daemons' health check (deploy/Dockerfile) asks as the read-only viewer; the robot and
  // the controller start once attractord is healthy.
  EXPECT_EQ(Count(c, "ATTRACTOR_HEALTH_IDENTITY: /security/healthcheck\n"), 2u) << c;
  EXPECT_THAT(c, HasSubstr("depends_on:\n      attractord:\n        condition: service_healthy\n"));
  EXPECT_THAT(c, HasSubstr("attractor-security:/security:ro"));
  EXPECT_THAT(c, HasSubstr("condition: service_completed_successfully"));
  // Two daemons share a PostgreSQL store, whose cluster is on a volume; the password reaches
  // them in the environment, never on a command line.
  EXPECT_THAT(c, HasSubstr("- attractord\n    - --store\n    - "
                           "postgresql://attractor@127.0.0.1:5433/postgres\n    - --daemon-id\n"
                           "    - attractord-a\n"));
  EXPECT_THAT(c, HasSubstr("    - attractord-b\n"));
  EXPECT_THAT(c, HasSubstr("attractor-pg:/pgdata:rw"));
  // The server runs from ATTRACTOR_IMAGE plus PostgreSQL (deploy/Dockerfile, target postgres).
  EXPECT_THAT(c, HasSubstr("target: postgres\n"));
  EXPECT_THAT(c, HasSubstr("image: attractor:latest-postgres\n"));
  EXPECT_EQ(Count(c, "image: attractor:latest\n"), 7u) << c;
  // The store and the daemons restart when they fail; the robot keeps its outbox on a volume.
  EXPECT_EQ(Count(c, "restart: unless-stopped\n"), 4u) << c;
  EXPECT_THAT(c, HasSubstr("robot-outbox:/outbox:rw"));
  EXPECT_THAT(c, HasSubstr("condition: service_healthy"));
  EXPECT_THAT(c, HasSubstr("PGPASSWORD: attractor\n"));
  EXPECT_THAT(c, Not(HasSubstr("attractor:attractor@")));
  // The robot streams a LASA CSV from the shared datasets, mounted read-only.
  EXPECT_THAT(c, HasSubstr("- attractor_robot\n"));
  EXPECT_THAT(c, HasSubstr("- /datasets/lasa/Angle.csv\n"));
  // docker-compose resolves relative paths lexically (a symlinked ../shared stays as spelled).
  const std::string datasets =
      (std::filesystem::path(DeployDir()) / "../../shared/datasets").lexically_normal().string();
  EXPECT_THAT(c, HasSubstr(datasets + ":/datasets:ro"));
  EXPECT_THAT(c, HasSubstr("- attractor_controller\n"));
  // The CLI is a profile, not started by `up`.
  EXPECT_THAT(c, HasSubstr("entrypoint:\n    - attractorctl\n"));
  EXPECT_THAT(c, HasSubstr("profiles:\n    - ctl\n"));
}

TEST_F(ComposeTest, DatasetsFolderAndDomainAreSettings) {
  const ShellResult r = Shell(std::string(kUnsetSettings) +
                              "ATTRACTOR_DATASETS=/srv/lasa-data ATTRACTOR_DOMAIN=42 "
                              "ATTRACTOR_CSV=lasa/Sine.csv docker-compose -f " +
                              ComposeFile() + " config");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_THAT(r.output, HasSubstr("/srv/lasa-data:/datasets:ro"));
  EXPECT_THAT(r.output, HasSubstr("- /datasets/lasa/Sine.csv\n"));
  EXPECT_THAT(r.output, HasSubstr("- --domain\n    - '42'\n"));
  EXPECT_THAT(r.output, HasSubstr("ATTRACTOR_DOMAIN: '42'\n"));
  EXPECT_THAT(r.output, Not(HasSubstr("shared/datasets:/datasets")));
}

}  // namespace
