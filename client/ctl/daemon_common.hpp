#pragma once
// What attractorctl's daemon verbs share (daemon_common.cpp): joining the domain under the
// selected DDS profile, one admin exchange with its error handling, and the output helpers
// (human-readable lines, or one JSON object per line with --json).
#include <attractor.h>

#include <nlohmann/json.hpp>
#include <string>
#include <string_view>

#include "attractor/client/admin_client.hpp"
#include "attractor/dds/entity.hpp"
#include "commands.hpp"

namespace attractor::ctl {

using nlohmann::json;

void PrintJson(const json& j);
/// A field for human-readable output: strings as they are, numbers and the rest as JSON, "-"
/// when absent or null.
std::string Field(const json& j, const char* key);
/// `j` with every floating-point number rounded to 6 significant digits (for people).
json Brief(const json& j);
bool Flag(const json& j, const char* key);
/// `key`'s array, or an empty one.
const json& Array(const json& j, const char* key);
std::string DomainText(const GlobalOptions& g);
std::string SecondsText(double s);
/// RFC 3339 UTC with milliseconds, as the daemon writes times: "2026-12-14T23:10:00.123Z".
std::string Rfc3339(const attractor_msg_Time& t);
dds_domainid_t Domain(const GlobalOptions& g);
/// The participant of a daemon verb, under the profile CYCLONEDDS_URI (or --identity) selects,
/// said on stderr once it exists. Refused credentials throw dds::CredentialError (exit 3).
dds::Participant Join(const GlobalOptions& g);
/// "reach v2 (parent 1): K 5, stable, ok, created 2026-..., active, pinned"
std::string VersionLine(const json& v);

struct Reply {
  client::AdminResult result;
  json payload;  ///< payload_json parsed; null when empty.
};

/// Sends `call` and waits for the reply. Returns kExitOk with *out filled, or the exit code after
/// printing why: kExitTimeout without a reply, kExitFailed for an error status or a payload that
/// is not JSON.
int Ask(const GlobalOptions& g, client::AdminClient& admin, const client::AdminCall& call,
        std::string_view verb, Reply* out);
/// Ask on a participant of its own (one exchange).
int Ask(const GlobalOptions& g, const client::AdminCall& call, std::string_view verb, Reply* out);

// The verbs, by group (each file registers its own).
/// status, skills (status_commands.cpp).
void RegisterStatusCommands(CLI::App& app, int* exit_code, const GlobalOptions* globals);
/// versions, diff, tag, note, refit, export, import (registry_commands.cpp).
void RegisterRegistryCommands(CLI::App& app, int* exit_code, const GlobalOptions* globals);
/// pin, unpin, rollback, delete (alias_commands.cpp).
void RegisterAliasCommands(CLI::App& app, int* exit_code, const GlobalOptions* globals);
/// batches, approve, reject, exclude, include, gc (supervision_commands.cpp).
void RegisterSupervisionCommands(CLI::App& app, int* exit_code, const GlobalOptions* globals);
/// submit, watch (batch_commands.cpp).
void RegisterBatchCommands(CLI::App& app, int* exit_code, const GlobalOptions* globals);

}  // namespace attractor::ctl
