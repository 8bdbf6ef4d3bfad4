#pragma once
// The pages' bodies, rendered from the daemon's JSON documents (the CLI's JSON). Every text from
// the bus is escaped (html.hpp).
#include <map>
#include <string>
#include <utility>
#include <vector>

#include "html.hpp"

namespace attractor::web {

/// Whether a page draws the operators' controls, and the CSRF value their forms carry.
struct Controls {
  bool on = false;
  std::string csrf;
};

/// skills: LIST_SKILLS' "skills"; status: STATUS (null when it did not answer); active: SHOW of
/// each skill's active version by name (absent when it has none).
std::string SkillsBody(const json& skills, const json& status,
                       const std::map<std::string, json>& active);

/// versions, batches: the CLI's records (LIST_VERSIONS, LIST_BATCHES with "skill");
/// line: the skill's LIST_SKILLS record (null when absent).
std::string SkillBody(const std::string& skill, const json& line, const json& versions,
                      const json& batches, const Controls& controls);

/// show: SHOW's document; batches: the skill's batch records (for the lineage's robots);
/// figure_note: what the figure draws (e.g. "demonstrations of batches 3, 4").
std::string VersionBody(const std::string& skill, const json& show, const json& batches,
                        const std::string& figure_note, const Controls& controls);

/// diff: the CLI's `diff --json` document; versions: the skill's records (for the form).
std::string DiffBody(const std::string& skill, const json& diff, const json& versions);

std::string StatusBody(const json& status);

/// An error page's body: what failed and why (the daemon's message, escaped).
std::string ErrorBody(int http_status, const std::string& what, const std::string& reason);

/// A message at the top of a page after an action (?done=... / ?failed=...).
std::string Flash(const std::string& text, bool error);

}  // namespace attractor::web
