#pragma once
/// @file admin_json.hpp
/// The JSON documents of the daemon's read verbs as `attractorctl --json` prints them, for every
/// program that shows them (attractorctl, attractor-web's /api/, the Python client): the records
/// of `versions` and `batches` with their skill, and `diff` of two `show` documents. One
/// definition each in schema/attractor-cli.v1.schema.json (version, batch, diff).
#include <nlohmann/json.hpp>
#include <string>

namespace attractor::client {

/// The array `key` of a reply's payload (LIST_VERSIONS: "versions", LIST_BATCHES: "batches"),
/// each record with "skill" set: what `attractorctl --json versions` / `batches` print, one
/// record per line. An absent or non-array `key` gives an empty array.
nlohmann::json RecordsWithSkill(const nlohmann::json& payload, const char* key,
                                const std::string& skill);

/// `diff SKILL A B`: the compared fields of two SHOW documents (what a version is and how it
/// scores: K, stable, status, tags, note, lineage, parameters.*, metrics.*, ...; not where it is
/// now, active or created_at), nested objects flattened with dots, in a's order then b's new
/// ones, each {field, a, b, same}; "changed" the number that differ; the batches only one of them
/// was learned from.
nlohmann::json DiffVersions(const std::string& skill, const nlohmann::json& a,
                            const nlohmann::json& b);

}  // namespace attractor::client
