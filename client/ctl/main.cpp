// attractorctl: learn, inspect and convert models offline, and operate the daemon over DDS.
#include <spdlog/cfg/env.h>
#include <spdlog/sinks/stdout_color_sinks.h>
#include <spdlog/spdlog.h>

#include <CLI/CLI.hpp>
#include <algorithm>
#include <cctype>
#include <cstdio>
#include <exception>
#include <string>
#include <vector>

#include "attractor/dds/security.hpp"
#include "attractor/model/error.hpp"
#include "commands.hpp"
#include "common.hpp"

namespace {

// Edit distance (insertions, deletions, substitutions, transpositions of neighbours).
std::size_t Distance(const std::string& a, const std::string& b) {
  std::vector<std::vector<std::size_t>> d(a.size() + 1, std::vector<std::size_t>(b.size() + 1));
  for (std::size_t i = 0; i <= a.size(); ++i) d[i][0] = i;
  for (std::size_t j = 0; j <= b.size(); ++j) d[0][j] = j;
  for (std::size_t i = 1; i <= a.size(); ++i) {
    for (std::size_t j = 1; j <= b.size(); ++j) {
      d[i][j] = std::min(
          {d[i - 1][j] + 1, d[i][j - 1] + 1, d[i - 1][j - 1] + (a[i - 1] == b[j - 1] ? 0 : 1)});
      if (i > 1 && j > 1 && a[i - 1] == b[j - 2] && a[i - 2] == b[j - 1]) {
        d[i][j] = std::min(d[i][j], d[i - 2][j - 2] + 1);
      }
    }
  }
  return d[a.size()][b.size()];
}

// The nearest of `names` to `word` (within 2 edits, or a prefix either way); "" when none.
std::string Nearest(const std::string& word, const std::vector<std::string>& names) {
  std::string best;
  std::size_t best_d = 3;
  for (const std::string& n : names) {
    std::size_t d = Distance(word, n);
    if (word.size() >= 3 && (n.rfind(word, 0) == 0 || word.rfind(n, 0) == 0))
      d = std::min<std::size_t>(d, 1);
    if (d < best_d) {
      best_d = d;
      best = n;
    }
  }
  return best;
}

// A malformed command line in the user's terms: an unknown verb or flag named, with the nearest
// known one ("did you mean --demos?"); false when the error is of another kind.
bool ExplainTypo(CLI::App& app, int argc, char** argv) {
  std::vector<std::string> verbs;
  for (const CLI::App* sub : app.get_subcommands([](const CLI::App*) { return true; })) {
    verbs.push_back(sub->get_name());
  }
  const std::vector<CLI::App*> chosen = app.get_subcommands();
  if (chosen.empty()) {
    for (int i = 1; i < argc; ++i) {
      const std::string word = argv[i];
      if (word.empty() || word[0] == '-') continue;
      if (std::find(verbs.begin(), verbs.end(), word) != verbs.end()) return false;
      const std::string near = Nearest(word, verbs);
      std::fprintf(stderr, "attractorctl: unknown verb '%s'%s (attractorctl --help lists them)\n",
                   word.c_str(), near.empty() ? "" : (": did you mean " + near + "?").c_str());
      return true;
    }
    return false;
  }
  CLI::App* verb = chosen.front();
  std::vector<std::string> flags;
  for (const CLI::App* scope :
       {static_cast<const CLI::App*>(verb), static_cast<const CLI::App*>(&app)}) {
    for (const CLI::Option* o : scope->get_options()) {
      for (const std::string& l : o->get_lnames()) flags.push_back("--" + l);
      for (const std::string& s : o->get_snames()) flags.push_back("-" + s);
    }
  }
  for (int i = 1; i < argc; ++i) {
    std::string word = argv[i];
    if (word.size() < 2 || word[0] != '-' || word == "--") continue;
    // A negative number is a value, not a flag.
    if (std::isdigit(static_cast<unsigned char>(word[1])) != 0 || word[1] == '.') continue;
    word = word.substr(0, word.find('='));
    if (std::find(flags.begin(), flags.end(), word) != flags.end()) continue;
    const std::string near = Nearest(word, flags);
    std::fprintf(
        stderr, "attractorctl %s: unknown option %s%s (attractorctl %s --help lists them)\n",
        verb->get_name().c_str(), word.c_str(),
        near.empty() ? "" : (": did you mean " + near + "?").c_str(), verb->get_name().c_str());
    return true;
  }
  return false;
}

}  // namespace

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
      "import, batches, export-batch, approve, reject, exclude, include, gc.\n"
      "Global options (before or after the verb): --domain ID, --timeout S, --json,\n"
      "--identity DIR (a DDS Security identity made by deploy/security/make-identities.sh).\n"
      "Exit codes: 0 ok (accepted, or a duplicate batch), 2 bad input, 3 failed or rejected\n"
      "(the daemon's message on stderr), not permitted or credentials refused, 4 no reply from\n"
      "the daemon within --timeout, 6 submit --wait: held for review.");
  attractor::ctl::GlobalOptions globals;
  attractor::ctl::AddGlobalOptions(app, &globals);
  int exit_code = attractor::ctl::kExitOk;
  attractor::ctl::RegisterCluster(app, &exit_code);
  attractor::ctl::RegisterBagInfo(app, &exit_code, &globals);
  attractor::ctl::RegisterModelCommands(app, &exit_code, &globals);
  attractor::ctl::RegisterPlot(app, &exit_code, &globals);
  attractor::ctl::RegisterUpdate(app, &exit_code);
  attractor::ctl::RegisterDaemonCommands(app, &exit_code, &globals);
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    // --help prints and exits 0; every malformed command line is bad input, a typo said with
    // the nearest verb or flag.
    const bool unknown =
        dynamic_cast<const CLI::ExtrasError*>(&e) != nullptr ||
        (dynamic_cast<const CLI::RequiredError*>(&e) != nullptr && app.get_subcommands().empty());
    if (unknown && ExplainTypo(app, argc, argv)) return attractor::ctl::kExitError;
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
