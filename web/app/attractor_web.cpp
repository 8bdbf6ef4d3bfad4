// attractor-web: the browser console of a running attractord, over DDS.
//
//   attractor-web --listen 127.0.0.1:8080 [--domain N] [--identity DIR] [--token-file PATH]
//
// A viewer identity gives a read-only console; an operator identity adds the actions, which
// need the access token printed at start (and written to --token-file).
#include <fcntl.h>
#include <httplib.h>
#include <spdlog/spdlog.h>
#include <sys/stat.h>
#include <unistd.h>

#include <CLI/CLI.hpp>
#include <cerrno>
#include <chrono>
#include <csignal>
#include <cstdio>
#include <cstring>
#include <string>
#include <thread>

#include "attractor/client/admin_client.hpp"
#include "attractor/dds/entity.hpp"
#include "attractor/dds/security.hpp"
#include "attractor/web/console.hpp"

namespace {

httplib::Server* g_server = nullptr;

void Stop(int) {
  if (g_server != nullptr) g_server->stop();
}

// "HOST:PORT" (or ":PORT", "PORT": 127.0.0.1).
bool ParseListen(const std::string& text, std::string* host, int* port) {
  const std::size_t colon = text.rfind(':');
  const std::string port_text = colon == std::string::npos ? text : text.substr(colon + 1);
  *host = colon == std::string::npos || colon == 0 ? "127.0.0.1" : text.substr(0, colon);
  if (host->size() > 2 && host->front() == '[' && host->back() == ']') {
    *host = host->substr(1, host->size() - 2);
  }
  try {
    std::size_t used = 0;
    const int p = std::stoi(port_text, &used);
    if (used != port_text.size() || p < 0 || p > 65535) return false;
    *port = p;
  } catch (const std::exception&) {
    return false;
  }
  return true;
}

bool WriteTokenFile(const std::string& path, const std::string& token) {
  const std::string tmp = path + ".tmp";
  const int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0600);
  if (fd < 0) return false;
  const std::string text = token + "\n";
  const bool ok = ::write(fd, text.data(), text.size()) == static_cast<ssize_t>(text.size()) &&
                  ::fchmod(fd, 0600) == 0 && ::fsync(fd) == 0;
  ::close(fd);
  return ok && std::rename(tmp.c_str(), path.c_str()) == 0;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{
      "attractor-web: the browser console of attractord (skills, versions, batches, vector "
      "fields; operator actions with an operator identity and the access token)"};
  app.footer(
      "Exit codes: 0 stopped, 1 cannot listen or other errors, 2 bad command line, 3 "
      "credentials refused.");
  std::string listen = "127.0.0.1:8080";
  int domain = -1;
  std::string identity;
  std::string token_file;
  bool allow_plain = false;
  double timeout = 10.0;
  double poll = 2.0;
  std::string log_level = "info";
  app.add_option("--listen", listen,
                 "HOST:PORT to serve on (default 127.0.0.1:8080: this machine only; 0.0.0.0:PORT "
                 "serves every interface; port 0 picks a free one)");
  app.add_option("--domain", domain, "DDS domain id of the daemon (default: Cyclone's default)")
      ->check(CLI::Range(0, 232));
  app.add_option("--identity", identity,
                 std::string("DIR: ") + attractor::dds::kIdentityHelp +
                     " A viewer's gives a read-only console, an operator's the actions.");
  app.add_option("--token-file", token_file,
                 "Also write the operators' access token to this file (mode 0600), for scripts");
  app.add_flag("--allow-plain", allow_plain,
               "Run on the plain DDS profile (no DDS Security); refused unless given");
  app.add_option("--timeout", timeout, "Seconds to wait for each answer of the daemon")
      ->check(CLI::Range(0.1, 600.0));
  app.add_option("--poll", poll, "Seconds between open pages' checks for changes")
      ->check(CLI::Range(0.2, 600.0));
  app.add_option("--log-level", log_level, "trace, debug, info, warn, error")
      ->check(CLI::IsMember({"trace", "debug", "info", "warn", "error"}));
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e) == 0 ? 0 : 2;  // --help is 0; a malformed command line is bad input, 2
  }
  spdlog::set_level(spdlog::level::from_str(log_level));
  spdlog::set_pattern("%Y-%m-%dT%H:%M:%S.%e %^%l%$ attractor-web: %v");

  std::string host;
  int port = 0;
  if (!ParseListen(listen, &host, &port)) {
    std::fprintf(stderr,
                 "attractor-web: --listen \"%s\": must be HOST:PORT with PORT in 0..65535\n",
                 listen.c_str());
    return 2;
  }
  try {
    if (!identity.empty()) attractor::dds::UseIdentity(identity);
    if (!allow_plain) {
      attractor::dds::RequireSecurity(
          "attractor-web (give --identity DIR, a viewer's or an operator's, or --allow-plain)");
    }
    const attractor::dds::SecurityProfile profile = attractor::dds::ReadSecurityProfile();
    attractor::dds::Participant participant(domain >= 0 ? static_cast<dds_domainid_t>(domain)
                                                        : DDS_DOMAIN_DEFAULT);
    attractor::client::AdminClient admin(
        participant, "attractor-web-" + std::to_string(static_cast<long long>(::getpid())));
    attractor::web::ConsoleOptions options;
    options.actions = admin.MayChangeState();
    options.poll_seconds = poll;
    options.identity = profile.secured ? profile.name + " (DDS Security)" : "plain DDS profile";
    if (options.actions) options.token = attractor::web::NewToken();
    const auto limit = std::chrono::duration_cast<std::chrono::nanoseconds>(
        std::chrono::duration<double>(timeout));
    attractor::web::Console console(
        [&admin, limit](const attractor::client::AdminCall& call) {
          return admin.Call(call, limit);
        },
        options);

    httplib::Server server;
    console.Mount(server);
    const int bound = port == 0 ? server.bind_to_any_port(host) : port;
    if (port != 0 && !server.bind_to_port(host, port)) {
      std::fprintf(stderr, "attractor-web: cannot listen on %s:%d: %s\n", host.c_str(), port,
                   std::strerror(errno));
      return 1;
    }
    if (bound < 0) {
      std::fprintf(stderr, "attractor-web: cannot listen on %s: no free port\n", host.c_str());
      return 1;
    }
    spdlog::info("{}", profile.StartLine());
    const std::string url = "http://" +
                            (host.find(':') != std::string::npos ? "[" + host + "]" : host) + ":" +
                            std::to_string(bound);
    if (options.actions) {
      if (!token_file.empty() && !WriteTokenFile(token_file, options.token)) {
        std::fprintf(stderr, "attractor-web: --token-file %s: cannot write it: %s\n",
                     token_file.c_str(), std::strerror(errno));
        return 1;
      }
      std::printf("attractor-web: operator console on %s (actions need the access token)\n",
                  url.c_str());
      std::printf("attractor-web: sign in: %s/login?token=%s\n", url.c_str(),
                  options.token.c_str());
      if (!token_file.empty()) std::printf("attractor-web: token in %s\n", token_file.c_str());
    } else {
      std::printf("attractor-web: read-only console on %s (a viewer identity: no actions)\n",
                  url.c_str());
    }
    std::printf("attractor-web: listening on %s\n", url.c_str());
    std::fflush(stdout);
    if (host != "127.0.0.1" && host != "localhost" && host != "::1") {
      spdlog::warn("serving on {} (every network interface that reaches it, not only this machine)",
                   host);
    }
    g_server = &server;
    std::signal(SIGINT, Stop);
    std::signal(SIGTERM, Stop);
    server.listen_after_bind();
    g_server = nullptr;
    spdlog::info("stopped");
    return 0;
  } catch (const attractor::dds::CredentialError& e) {
    std::fprintf(stderr, "attractor-web: DDS credentials refused: %s\n", e.what());
    return 3;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "attractor-web: %s\n", e.what());
    return 1;
  }
}
