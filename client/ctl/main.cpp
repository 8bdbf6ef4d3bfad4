// attractorctl: learn, inspect and convert models offline, and operate the daemon over DDS.
#include <spdlog/cfg/env.h>
#include <spdlog/sinks/stdout_color_sinks.h>
#include <spdlog/spdlog.h>

#include <CLI/CLI.hpp>
#include <cstdio>
#include <exception>

#include "attractor/dds/security.hpp"
#include "attractor/model/error.hpp"
#include "commands.hpp"
#include "common.hpp"

int main(int argc, char** argv) {
  // attractorctl reports outcomes itself; library logs (e.g. the batch publisher's) are off
  // unless SPDLOG_LEVEL asks for them (e.g. SPDLOG_LEVEL=debug), and go to stderr: stdout
  // carries results only.
  spdlog::set_default_logger(spdlog::stderr_color_mt("attractorctl"));
  spdlog::set_level(spdlog::level::off);
  spdlog::cfg::load_env_levels();

  CLI::App app{
      "attractorctl: stable motion policies from demonstrations (PC-GMM + LPV-DS), "
      "offline and through the attractord daemon"};
  app.require_subcommand(1);
  app.fallthrough();  // subcommands inherit it: global options may also follow the verb
  app.footer(
      "Offline verbs: cluster, fit, eval, show --model, convert, plot, update.\n"
      "Daemon verbs (over DDS; CYCLONEDDS_URI selects the Cyclone configuration, e.g.\n"
      "file:///path/to/deploy/cyclonedds-loopback.xml): status, skills, versions, show SKILL,\n"
      "diff, tag, note, eval SKILL, submit, watch, pin, unpin, rollback, refit, delete, export,\n"
      "import.\n"
      "Global options (before or after the verb): --domain ID, --timeout S, --json,\n"
      "--identity DIR (a DDS Security identity made by deploy/security/make-identities.sh).\n"
      "Exit codes: 0 ok (accepted, or a duplicate batch), 2 bad input, 3 failed or rejected\n"
      "(the daemon's message on stderr), 4 no reply from the daemon within --timeout.");
  attractor::ctl::GlobalOptions globals;
  attractor::ctl::AddGlobalOptions(app, &globals);
  int exit_code = attractor::ctl::kExitOk;
  attractor::ctl::RegisterCluster(app, &exit_code);
  attractor::ctl::RegisterBagInfo(app, &exit_code, &globals);
  attractor::ctl::RegisterModelCommands(app, &exit_code, &globals);
  attractor::ctl::RegisterPlot(app, &exit_code);
  attractor::ctl::RegisterUpdate(app, &exit_code);
  attractor::ctl::RegisterDaemonCommands(app, &exit_code, &globals);
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    // --help prints and exits 0; every malformed command line is bad input.
    return app.exit(e) == 0 ? attractor::ctl::kExitOk : attractor::ctl::kExitError;
  } catch (const attractor::dds::PermissionError& e) {
    std::fprintf(stderr, "attractorctl: %s\n", e.what());
    return attractor::ctl::kExitFailed;
  } catch (const attractor::dds::CredentialError& e) {
    std::fprintf(stderr, "attractorctl: DDS credentials refused: %s\n", e.what());
    return attractor::ctl::kExitFailed;
  } catch (const attractor::ctl::UnstableModel& e) {
    std::fprintf(stderr, "attractorctl: %s\n", e.what());
    return attractor::ctl::kExitFailed;
  } catch (const attractor::core::Error& e) {
    std::fprintf(stderr, "attractorctl: error: %s\n", e.what());
    return attractor::ctl::kExitError;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "attractorctl: error: %s\n", e.what());
    return attractor::ctl::kExitError;
  }
  return exit_code;
}
