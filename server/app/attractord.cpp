// attractord: the learning daemon. Configuration: defaults < --config FILE (YAML) < flags.
// Runs until SIGINT or SIGTERM, then finishes the learning job in progress and exits 0.
// Exit codes: 0 clean shutdown, 2 invalid configuration or flags, 1 failure to start or run.
#include <signal.h>
#include <spdlog/spdlog.h>

#include <CLI/CLI.hpp>
#include <cstdio>
#include <exception>
#include <optional>
#include <string>
#include <thread>

#include "attractor/dds/security.hpp"
#include "attractor/model/error.hpp"
#include "attractor/server/config.hpp"
#include "attractor/server/daemon.hpp"

int main(int argc, char** argv) {
  using attractor::server::DaemonConfig;
  CLI::App app{
      "attractord: learns stable motion policies (PC-GMM + LPV-DS) from demonstration batches "
      "received over DDS, stores every version and publishes the active model of every skill"};
  app.footer(
      "Exit codes: 0 stopped (SIGTERM, SIGINT), 1 could not serve (another daemon with the same "
      "id or store, other errors), 2 bad command line, 3 credentials refused or not permitted.");
  std::string config_file;
  std::optional<std::string> data_dir;
  std::optional<std::string> store;
  std::optional<int> domain;
  std::optional<std::string> log_level;
  std::optional<std::string> daemon_id;
  std::optional<std::string> variant;
  std::optional<int> workers;
  std::optional<double> lease_s;
  bool print_config = false;
  bool require_security = false;
  std::string identity;
  app.add_option("--config", config_file, "YAML configuration file (see deploy/attractord.yaml)");
  app.add_option("--data-dir", data_dir, "Folder of the store (created if missing)");
  app.add_option("--store", store,
                 "The store: a PostgreSQL URI (postgresql://user@host:port/db) that several "
                 "daemons share, or a SQLite file (default: attractor.db in --data-dir)");
  app.add_option("--domain", domain, "DDS domain id, 0..232 (CYCLONEDDS_URI configures DDS)");
  app.add_option("--log-level", log_level, "trace, debug, info, warn, error, critical, off");
  app.add_option("--daemon-id", daemon_id,
                 "Id on the status topic (default attractord-<host>-<pid>)");
  app.add_option("--variant", variant, "Stability variant of first fits and refits: o1 or o3");
  app.add_option("--workers", workers, "Learning threads");
  app.add_option("--lease-s", lease_s,
                 "Shared store: seconds after its last heartbeat that a daemon's skills go to "
                 "the others (default 5)");
  app.add_option("--identity", identity, std::string("DIR: ") + attractor::dds::kIdentityHelp);
  app.add_flag("--require-security", require_security, attractor::dds::kRequireSecurityHelp);
  app.add_flag("--print-config", print_config,
               "Print the effective configuration (YAML) and exit without starting");
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e) == 0 ? 0 : 2;  // --help is 0; a malformed command line is bad input, 2
  }

  DaemonConfig config;
  try {
    if (!config_file.empty()) attractor::server::LoadConfigFile(config_file, config);
    if (data_dir) config.data_dir = *data_dir;
    if (store) config.store = *store;
    if (domain) config.domain = *domain;
    if (log_level) config.log_level = *log_level;
    if (daemon_id) config.daemon_id = *daemon_id;
    if (variant) config.learning.variant = attractor::core::ParseStabilityVariant(*variant);
    if (workers) config.learning.workers = *workers;
    if (lease_s) config.lease_s = *lease_s;
    if (require_security) config.require_security = true;
    config.Resolve();
    config.Validate();
  } catch (const attractor::core::Error& e) {
    std::fprintf(stderr, "attractord: configuration error: %s\n", e.what());
    return 2;
  }
  if (print_config) {
    std::printf("%s\n", config.ToYaml().c_str());
    return 0;
  }
  spdlog::set_level(spdlog::level::from_str(config.log_level));
  spdlog::set_pattern("%Y-%m-%dT%H:%M:%S.%e %^%l%$ attractord: %v");
  spdlog::info("effective configuration:\n{}", config.ToYaml());
  try {
    if (!identity.empty()) attractor::dds::UseIdentity(identity);
  } catch (const attractor::dds::CredentialError& e) {
    spdlog::critical("DDS credentials refused: {}", e.what());
    return 3;  // a refusal of credentials or permissions is 3 in every program
  }

  // Signals are received by sigwait below, never by a handler: every thread the daemon starts
  // inherits this mask.
  sigset_t signals;
  sigemptyset(&signals);
  sigaddset(&signals, SIGINT);
  sigaddset(&signals, SIGTERM);
  sigaddset(&signals, SIGUSR1);  // from main itself: the daemon stopped on its own
  pthread_sigmask(SIG_BLOCK, &signals, nullptr);

  try {
    attractor::server::Daemon daemon(config);
    // What Cyclone runs, said once the participant exists; the plain profile is a warning.
    const attractor::dds::SecurityProfile& profile = daemon.security_profile();
    if (profile.secured) {
      spdlog::info("{}", profile.Describe());
    } else {
      spdlog::warn("{} (--require-security or require_security: true refuses to run open)",
                   profile.Describe());
    }
    daemon.Start();
    // SIGINT/SIGTERM stop the daemon; so may the daemon itself (another daemon with another
    // store on the domain): then this thread is woken with SIGUSR1 to end.
    std::thread signal_thread([&daemon, &signals] {
      int signal_number = 0;
      sigwait(&signals, &signal_number);
      if (signal_number != SIGUSR1 && daemon.refusal().empty()) {
        spdlog::info("received {}, shutting down", signal_number == SIGINT ? "SIGINT" : "SIGTERM");
      }
      daemon.Stop();
    });
    daemon.Wait();
    pthread_kill(signal_thread.native_handle(), SIGUSR1);
    signal_thread.join();
    if (!daemon.refusal().empty()) return 1;
  } catch (const attractor::dds::CredentialError& e) {
    spdlog::critical("DDS credentials refused: {}", e.what());
    return 3;  // a refusal of credentials or permissions is 3 in every program
  } catch (const attractor::dds::DdsError& e) {
    if (e.code() == DDS_RETCODE_NOT_ALLOWED_BY_SECURITY) {
      spdlog::critical(
          "not permitted: the DDS identity \"{}\" may not run the daemon ({}): its permissions "
          "are not a daemon's (make one with deploy/security/make-identities.sh DIR --daemon "
          "NAME)",
          attractor::dds::ReadSecurityProfile().name, e.what());
      return 3;
    }
    spdlog::critical("{}", e.what());
    return 1;
  } catch (const std::exception& e) {
    spdlog::critical("{}", e.what());
    return 1;
  }
  return 0;
}
