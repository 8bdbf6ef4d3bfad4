// attractorctl: learn, inspect and convert models offline (the daemon's admin verbs join later).
#include <CLI/CLI.hpp>
#include <cstdio>
#include <exception>

#include "attractor/core/error.hpp"
#include "commands.hpp"

int main(int argc, char** argv) {
  CLI::App app{"attractorctl: stable motion policies from demonstrations (PC-GMM + LPV-DS)"};
  app.require_subcommand(1);
  int exit_code = attractor::ctl::kExitOk;
  attractor::ctl::RegisterCluster(app, &exit_code);
  attractor::ctl::RegisterModelCommands(app, &exit_code);
  attractor::ctl::RegisterPlot(app, &exit_code);
  attractor::ctl::RegisterUpdate(app, &exit_code);
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  } catch (const attractor::core::Error& e) {
    std::fprintf(stderr, "attractorctl: error: %s\n", e.what());
    return attractor::ctl::kExitError;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "attractorctl: error: %s\n", e.what());
    return attractor::ctl::kExitError;
  }
  return exit_code;
}
