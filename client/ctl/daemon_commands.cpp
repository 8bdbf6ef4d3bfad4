// attractorctl's daemon verbs: status, skills, versions, show SKILL, diff, tag, note, submit,
// watch, pin, unpin, rollback, refit, delete, export, import (and eval SKILL's fetch). Each is one
// admin request/reply exchange (client::AdminClient), except submit (client::BatchPublisher, waits
// for the batch's acknowledgement) and watch (reads the model topic itself, so that every version
// is printed). The verbs live in one file per group; this one registers them all.
//
// Output: human-readable lines by default; with --json one JSON object per result line (the
// daemon's payload_json documents, see idl/attractor.idl). Errors and notices go to stderr.
#include "commands.hpp"
#include "daemon_common.hpp"

namespace attractor::ctl {

void RegisterDaemonCommands(CLI::App& app, int* exit_code, const GlobalOptions* globals) {
  RegisterStatusCommands(app, exit_code, globals);
  RegisterRegistryCommands(app, exit_code, globals);
  RegisterBatchCommands(app, exit_code, globals);
  RegisterAliasCommands(app, exit_code, globals);
  RegisterSupervisionCommands(app, exit_code, globals);
}

}  // namespace attractor::ctl
