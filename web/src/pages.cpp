#include "pages.hpp"

#include <algorithm>
#include <cstdio>
#include <string>

namespace attractor::web {
namespace {

std::string SkillLink(const std::string& skill) {
  return "<a href=\"/skills/" + Escape(skill) + "\">" + Escape(skill) + "</a>";
}

std::string VersionLink(const std::string& skill, long long version) {
  if (version <= 0) return "-";
  const std::string v = std::to_string(version);
  return "<a href=\"/skills/" + Escape(skill) + "/versions/" + v + "\">v" + v + "</a>";
}

std::string Mark(const char* kind, const std::string& text) {
  return std::string("<span class=\"mark ") + kind + "\">" + Escape(text) + "</span>";
}

// A one-button form posting `action` on `skill` with hidden fields.
std::string Button(const Controls& c, const std::string& skill, const std::string& action,
                   const std::vector<std::pair<std::string, std::string>>& fields,
                   const std::string& label, const std::string& confirm = "") {
  std::string out = "<form class=\"inline\" method=\"post\" action=\"/skills/" + Escape(skill) +
                    "/" + Escape(action) + "\"";
  if (!confirm.empty()) out += " data-confirm=\"" + Escape(confirm) + "\"";
  out += "><input type=\"hidden\" name=\"csrf\" value=\"" + Escape(c.csrf) + "\">";
  for (const auto& [name, value] : fields) {
    out += "<input type=\"hidden\" name=\"" + Escape(name) + "\" value=\"" + Escape(value) + "\">";
  }
  out += "<button type=\"submit\" data-action=\"" + Escape(action) + "\">" + Escape(label) +
         "</button></form>";
  return out;
}

std::string Tags(const json& record) {
  std::string out;
  for (const json& t : Array(record, "tags"))
    out += Mark("tag", t.is_string() ? t.get<std::string>() : t.dump());
  return out;
}

std::string FirstLine(const std::string& text) { return text.substr(0, text.find('\n')); }

std::string Percent(double fraction) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.0f %%", 100.0 * fraction);
  return buf;
}

std::string Warnings(const json& warnings) {
  std::string out;
  for (const json& w : warnings) {
    if (!w.is_object()) continue;
    out += "<span class=\"mark warning\" title=\"" + Escape(Text(w, "message")) + "\">" +
           Escape(Text(w, "code")) + "</span>";
  }
  return out;
}

const json* FindSkill(const json& list, const std::string& skill) {
  for (const json& k : list) {
    if (Text(k, "skill") == skill) return &k;
  }
  return nullptr;
}

// Key / value rows of an object's scalars (objects and arrays as compact JSON).
std::string FieldsTable(const json& object) {
  std::string out = "<table class=\"fields\">";
  if (object.is_object()) {
    for (auto it = object.begin(); it != object.end(); ++it) {
      out += "<tr><th>" + Escape(it.key()) + "</th><td>" + Cell(*it) + "</td></tr>";
    }
  }
  return out + "</table>";
}

}  // namespace

std::string Flash(const std::string& text, bool error) {
  return std::string("<div class=\"flash") + (error ? " error" : "") + "\" role=\"status\">" +
         Escape(text) + "</div>";
}

std::string SkillsBody(const json& skills, const json& status,
                       const std::map<std::string, json>& active) {
  std::string out = "<h1>Skills</h1>";
  if (status.is_object() && Text(status, "security_profile") == "plain") {
    out += Flash(
        "The daemon runs the plain DDS profile: no authentication, no encryption, no access "
        "control.",
        true);
  }
  if (!skills.is_array() || skills.empty()) {
    return out +
           "<p class=\"muted\" id=\"no-skills\">No skills yet: a robot teaches one by "
           "submitting a batch (attractorctl submit SKILL FILE.csv).</p>";
  }
  const json& per_skill = Array(status, "skills");
  const json& leases = Array(status, "leases");
  const json& recent = Array(status, "recent");
  out +=
      "<table id=\"skills\"><thead><tr><th>Skill</th><th>Active</th><th>K</th><th>e_dot</th>"
      "<th>Versions</th><th>Batches</th><th>Last batch</th><th>Queue</th><th>Review</th>"
      "<th>Warnings</th><th>Owner</th></tr></thead><tbody>";
  for (const json& k : skills) {
    const std::string skill = Text(k, "skill");
    const auto shown = active.find(skill);
    const json show = shown != active.end() ? shown->second : json();
    const json* st = FindSkill(per_skill, skill);
    std::string review = "-";
    if (st != nullptr && Integer(*st, "pending_review") > 0) {
      review = Mark("candidate",
                    "v" + std::to_string(Integer(*st, "pending_review")) + " awaits approval");
    }
    std::string last = "-";
    for (auto it = recent.rbegin(); it != recent.rend(); ++it) {
      if (Text(*it, "skill") == skill) {
        last =
            Escape(Text(*it, "batch")) + " &rarr; " + VersionLink(skill, Integer(*it, "version"));
        break;
      }
    }
    std::string owner = "-";
    for (const json& l : leases) {
      if (Text(l, "skill") == skill) owner = Escape(Text(l, "daemon"));
    }
    if (owner == "-" && status.is_object() && st != nullptr)
      owner = Escape(Text(status, "daemon_id"));
    std::string warnings = show.is_object() && show.contains("metrics")
                               ? Warnings(Array(show["metrics"], "warnings"))
                               : std::string();
    const std::string quarantined = Text(k, "quarantined");
    if (!quarantined.empty()) warnings += Mark("quarantined", "quarantined: " + quarantined);
    out += "<tr data-skill=\"" + Escape(skill) + "\"><td>" + SkillLink(skill) + "</td><td>" +
           VersionLink(skill, Integer(k, "active_version")) +
           (Flag(k, "pinned") ? " " + Mark("pinned", "pinned") : "") + "</td><td class=\"num\">" +
           Cell(show, "K") + "</td><td class=\"num\">" + Cell(show, "e_dot") +
           "</td><td class=\"num\">" + Cell(k, "latest_version") + "</td><td class=\"num\">" +
           Cell(k, "batches") + "</td><td>" + last + "</td><td class=\"num\">" +
           Cell(k, "queue_depth") + "</td><td>" + review + "</td><td>" +
           (warnings.empty() ? "-" : warnings) + "</td><td>" + owner + "</td></tr>";
  }
  return out + "</tbody></table>";
}

std::string SkillBody(const std::string& skill, const json& line, const json& versions,
                      const json& batches, const Controls& c) {
  std::string out = "<h1>Skill " + Escape(skill) + "</h1>";
  if (line.is_object()) {
    out += "<p>Active " + VersionLink(skill, Integer(line, "active_version")) +
           (Flag(line, "pinned") ? " " + Mark("pinned", "pinned") : "") + " &middot; " +
           Cell(line, "latest_version") + " version(s) &middot; " + Cell(line, "batches") +
           " batch(es) &middot; queue " + Cell(line, "queue_depth") + "</p>";
    if (!Text(line, "quarantined").empty()) {
      out += Flash("Quarantined: " + Text(line, "quarantined"), true);
    }
  }
  // Candidates first: they wait for a decision.
  for (const json& v : versions) {
    if (Text(v, "review") != "pending") continue;
    const std::string version = std::to_string(Integer(v, "version"));
    out += "<div class=\"flash\" id=\"candidate-" + version + "\">Candidate " +
           VersionLink(skill, Integer(v, "version")) +
           " is held for review; the skill's later batches wait.";
    if (c.on) {
      out += " " + Button(c, skill, "approve", {{"version", version}}, "Approve") + " " +
             Button(c, skill, "reject", {{"version", version}}, "Reject",
                    "Reject v" + version + "? Its batches are excluded.");
    }
    out += "</div>";
  }
  if (c.on) {
    out += "<form class=\"panel\" method=\"post\" action=\"/skills/" + Escape(skill) +
           "/annotate\"><input type=\"hidden\" name=\"csrf\" value=\"" + Escape(c.csrf) +
           "\"><label>Version <input name=\"version\" type=\"number\" min=\"1\" required "
           "size=\"5\"></label><select name=\"what\"><option value=\"tag\">tag</option>"
           "<option value=\"untag\">remove tag</option><option value=\"note\">note</option>"
           "</select><input name=\"text\" required maxlength=\"4096\" placeholder=\"text\">"
           "<button type=\"submit\" data-action=\"annotate\">Save</button></form>";
    out += "<div class=\"panel\">" +
           Button(c, skill, "unpin", {}, "Unpin (newest learned version active)") + " " +
           Button(c, skill, "rollback", {}, "Roll back to the previous version",
                  "Roll " + skill + " back to the version before the active one?") +
           "</div>";
  }
  out += "<h2>Versions</h2>";
  if (versions.empty()) {
    out += "<p class=\"muted\">No versions yet.</p>";
  } else {
    out +=
        "<table id=\"versions\"><thead><tr><th>Version</th><th>Parent</th><th>K</th>"
        "<th>Stable</th><th>Status</th><th>Variant</th><th>e_dot</th><th>RMSE</th>"
        "<th>DTWD</th><th>Created</th><th>Tags / note</th><th></th></tr></thead><tbody>";
    for (auto it = versions.rbegin(); it != versions.rend(); ++it) {
      const json& v = *it;
      const long long version = Integer(v, "version");
      const bool active = Flag(v, "active");
      const std::string review = Text(v, "review");
      std::string marks;
      if (active) marks += Mark("active", "active");
      if (active && line.is_object() && Flag(line, "pinned")) marks += Mark("pinned", "pinned");
      if (review == "pending") marks += Mark("candidate", "candidate");
      if (review == "rejected") marks += Mark("failed", "rejected");
      if (Text(v, "status") == "failed") marks += Mark("failed", "failed");
      const json metrics = v.contains("metrics") ? v["metrics"] : json::object();
      std::string notes = Tags(v);
      const std::string note = FirstLine(Text(v, "note"));
      if (!note.empty()) notes += " " + Escape(note);
      const std::string failure = Text(v, "failure_reason");
      if (!failure.empty()) notes += " <span class=\"muted\">" + Escape(failure) + "</span>";
      std::string controls;
      if (c.on && !active && Text(v, "status") == "ok" && review != "pending" &&
          review != "rejected") {
        controls = Button(c, skill, "pin", {{"version", std::to_string(version)}}, "Pin");
      }
      out += std::string("<tr data-version=\"") + std::to_string(version) + "\"" +
             (active                ? " class=\"active\""
              : review == "pending" ? " class=\"candidate\""
                                    : "") +
             "><td>" + VersionLink(skill, version) + " " + marks + "</td><td class=\"num\">" +
             Cell(v, "parent_version") + "</td><td class=\"num\">" + Cell(v, "K") + "</td><td>" +
             Cell(v, "stable") + "</td><td>" + Cell(v, "status") + "</td><td>" +
             Cell(v, "variant") + "</td><td class=\"num\">" + Cell(v, "e_dot") +
             "</td><td class=\"num\">" + Cell(metrics, "rmse") + "</td><td class=\"num\">" +
             Cell(metrics, "dtwd") + "</td><td>" + Cell(v, "created_at") + "</td><td>" + notes +
             "</td><td>" + controls + "</td></tr>";
    }
    out += "</tbody></table>";
    if (versions.size() >= 2) {
      out += "<form class=\"panel\" method=\"get\" action=\"/skills/" + Escape(skill) +
             "/diff\">Compare <select name=\"a\">";
      std::string options_a;
      std::string options_b;
      const long long last = Integer(versions.back(), "version");
      const long long before = Integer(versions[versions.size() - 2], "version");
      for (auto it = versions.rbegin(); it != versions.rend(); ++it) {
        const std::string v = std::to_string(Integer(*it, "version"));
        options_a += "<option value=\"" + v + "\"" +
                     (Integer(*it, "version") == before ? " selected" : "") + ">v" + v +
                     "</option>";
        options_b += "<option value=\"" + v + "\"" +
                     (Integer(*it, "version") == last ? " selected" : "") + ">v" + v + "</option>";
      }
      out += options_a + "</select> with <select name=\"b\">" + options_b +
             "</select><button type=\"submit\">Diff</button></form>";
    }
  }
  out += "<h2>Batches</h2>";
  if (batches.empty()) return out + "<p class=\"muted\">No batches.</p>";
  out +=
      "<table id=\"batches\"><thead><tr><th>Batch</th><th>Robot</th><th>Epoch / seq</th>"
      "<th>Received</th><th>Demos</th><th>Samples</th><th>Status</th><th>Version</th>"
      "<th title=\"e_dot of the batch under the model it was compared with\">Resemblance "
      "e_dot</th><th title=\"share of its points outside the model's Gaussians\">Outside</th>"
      "<th>Reason / warnings</th><th></th></tr></thead><tbody>";
  for (auto it = batches.rbegin(); it != batches.rend(); ++it) {
    const json& b = *it;
    const std::string id = std::to_string(Integer(b, "batch_id"));
    const std::string status = Text(b, "status");
    std::string e_dot = "-";
    std::string outside = "-";
    if (b.contains("resemblance") && b["resemblance"].is_object()) {
      e_dot = Cell(b["resemblance"], "e_dot");
      const auto o = b["resemblance"].find("outside_fraction");
      if (o != b["resemblance"].end() && o->is_number()) outside = Percent(o->get<double>());
    }
    std::string controls;
    if (c.on) {
      controls = status == "excluded"
                     ? Button(c, skill, "include", {{"batches", id}}, "Include")
                     : Button(c, skill, "exclude", {{"batches", id}}, "Exclude",
                              "Exclude batch " + id + " and learn " + skill + " without it?");
    }
    out += "<tr data-batch=\"" + id + "\" class=\"" + Escape(status) + "\"><td class=\"num\">" +
           id + "</td><td>" + Cell(b, "robot") + "</td><td>" + Cell(b, "epoch") + " / " +
           Cell(b, "sequence") + "</td><td>" + Cell(b, "received_at") + "</td><td class=\"num\">" +
           Cell(b, "demos") + "</td><td class=\"num\">" + Cell(b, "samples") + "</td><td>" +
           Escape(status) + "</td><td>" + VersionLink(skill, Integer(b, "version")) +
           "</td><td class=\"num\">" + e_dot + "</td><td class=\"num\">" + outside + "</td><td>" +
           Cell(b, "reason") + " " + Warnings(Array(b, "warnings")) + "</td><td>" + controls +
           "</td></tr>";
  }
  return out + "</tbody></table>";
}

std::string VersionBody(const std::string& skill, const json& v, const json& batches,
                        const std::string& figure_note, const Controls& c) {
  const long long version = Integer(v, "version");
  const std::string vt = std::to_string(version);
  std::string out = "<h1>" + SkillLink(skill) + " v" + vt + "</h1><p>";
  if (Flag(v, "active")) out += Mark("active", "active");
  if (Text(v, "review") == "pending") out += Mark("candidate", "candidate awaiting approval");
  if (Text(v, "status") == "failed") out += Mark("failed", "failed: " + Text(v, "failure_reason"));
  out += Tags(v) + " K " + Cell(v, "K") + " &middot; M " + Cell(v, "dim") + " &middot; " +
         Cell(v, "variant") + " &middot; " + Cell(v, "lyapunov") + " &middot; parent " +
         VersionLink(skill, Integer(v, "parent_version")) + " &middot; created " +
         Cell(v, "created_at") + "</p>";
  const std::string note = Text(v, "note");
  if (!note.empty()) out += "<h2>Note</h2><pre id=\"note\">" + Escape(note) + "</pre>";
  if (c.on) {
    out += "<div class=\"panel\">";
    if (Text(v, "review") == "pending") {
      out += Button(c, skill, "approve", {{"version", vt}}, "Approve") + " " +
             Button(c, skill, "reject", {{"version", vt}}, "Reject",
                    "Reject v" + vt + "? Its batches are excluded.");
    } else if (!Flag(v, "active") && Text(v, "status") == "ok") {
      out += Button(c, skill, "pin", {{"version", vt}}, "Pin this version");
    }
    out += "</div><form class=\"panel\" method=\"post\" action=\"/skills/" + Escape(skill) +
           "/annotate\"><input type=\"hidden\" name=\"csrf\" value=\"" + Escape(c.csrf) +
           "\"><input type=\"hidden\" name=\"version\" value=\"" + vt +
           "\"><select name=\"what\"><option value=\"tag\">tag</option><option "
           "value=\"untag\">remove tag</option><option value=\"note\">note</option></select>"
           "<input name=\"text\" required maxlength=\"4096\" placeholder=\"text\">"
           "<button type=\"submit\" data-action=\"annotate\">Save</button></form>";
  }
  out += "<div class=\"grid\"><div><h2>Vector field</h2>";
  if (Integer(v, "dim") == 2 || Integer(v, "dim") == 3) {
    out += "<div class=\"figure\"><object id=\"figure\" type=\"image/svg+xml\" data=\"/skills/" +
           Escape(skill) + "/versions/" + vt + "/figure.svg\">figure</object></div><p " +
           "class=\"muted\">" + Escape(figure_note) + "</p>";
  } else {
    out += "<p class=\"muted\">Only 2-D and 3-D models are drawn (M = " + Cell(v, "dim") + ").</p>";
  }
  out += "</div><div><h2>Metrics</h2>" +
         FieldsTable(v.contains("metrics") ? v["metrics"] : json::object());
  out += "<h2>Stability</h2><p>Margin " + Cell(v, "stability_margin") +
         "; each component's largest eigenvalue of its Lyapunov condition (stable when every "
         "one is &le; &minus;margin):</p><table id=\"eigenvalues\"><tr><th>k</th><th>"
         "&lambda;<sub>max</sub></th></tr>";
  int k = 0;
  for (const json& e : Array(v, "max_eigenvalue")) {
    out += "<tr><td class=\"num\">" + std::to_string(k++) + "</td><td class=\"num\">" + Cell(e) +
           "</td></tr>";
  }
  out += "</table></div></div>";
  out += "<h2>Learned from</h2>";
  const json& lineage = Array(v, "lineage");
  if (lineage.empty()) {
    out += "<p class=\"muted\">No batches (an imported model or a first fit).</p>";
  } else {
    out +=
        "<table id=\"lineage\"><tr><th>Batch</th><th>Robot</th><th>Received</th><th>Demos"
        "</th><th>Status</th></tr>";
    for (const json& id : lineage) {
      const json* found = nullptr;
      for (const json& b : batches) {
        if (b.is_object() && b.value("batch_id", json()) == id) found = &b;
      }
      out += "<tr><td class=\"num\">" + Cell(id) + "</td><td>" +
             (found ? Cell(*found, "robot") : "-") + "</td><td>" +
             (found ? Cell(*found, "received_at") : "-") + "</td><td class=\"num\">" +
             (found ? Cell(*found, "demos") : "-") + "</td><td>" +
             (found ? Cell(*found, "status") : "-") + "</td></tr>";
    }
    out += "</table>";
  }
  out += "<h2>Parameters</h2><pre id=\"parameters\">" +
         Escape(v.contains("parameters")
                    ? v["parameters"].dump(2, ' ', false, json::error_handler_t::replace)
                    : "{}") +
         "</pre>";
  return out;
}

std::string DiffBody(const std::string& skill, const json& diff, const json& versions) {
  (void)versions;
  std::string out = "<h1>" + SkillLink(skill) + ": " + VersionLink(skill, Integer(diff, "a")) +
                    " against " + VersionLink(skill, Integer(diff, "b")) + "</h1><p>" +
                    Cell(diff, "changed") +
                    " field(s) differ.</p><table id=\"diff\"><tr><th>Field</th><th>v" +
                    Cell(diff, "a") + "</th><th>v" + Cell(diff, "b") + "</th></tr>";
  for (const json& row : Array(diff, "fields")) {
    const bool same = Flag(row, "same");
    out += std::string("<tr") + (same ? "" : " class=\"candidate\"") + "><td>" +
           Cell(row, "field") + "</td><td>" + Cell(row, "a") + "</td><td>" + Cell(row, "b") +
           "</td></tr>";
  }
  out += "</table><p>Batches only in v" + Cell(diff, "a") + ": " + Cell(diff, "batches_only_a") +
         "; only in v" + Cell(diff, "b") + ": " + Cell(diff, "batches_only_b") + "</p>";
  return out;
}

std::string StatusBody(const json& s) {
  std::string out = "<h1>Daemon " + Cell(s, "daemon_id") + "</h1>";
  if (Text(s, "security_profile") == "plain") {
    out += Flash("Plain DDS profile: no authentication, no encryption, no access control.", true);
  }
  const std::string condition = Text(s, "condition");
  if (!condition.empty())
    out += Flash("Condition since " + Text(s, "condition_since") + ": " + condition, true);
  json scalars = json::object();
  for (auto it = s.begin(); it != s.end(); ++it) {
    if (!it->is_array() && !it->is_object()) scalars[it.key()] = *it;
  }
  out += FieldsTable(scalars);
  out +=
      "<h2>Skills</h2><table id=\"status-skills\"><tr><th>Skill</th><th>Active</th>"
      "<th>Latest</th><th>Pinned</th><th>Queue</th><th>Learning</th><th>Accepted</th>"
      "<th>Duplicate</th><th>Rejected</th><th>Failed</th><th>Review</th></tr>";
  for (const json& k : Array(s, "skills")) {
    const std::string skill = Text(k, "skill");
    out += "<tr><td>" + SkillLink(skill) + "</td><td>" +
           VersionLink(skill, Integer(k, "active_version")) + "</td><td>" +
           VersionLink(skill, Integer(k, "latest_version")) + "</td><td>" + Cell(k, "pinned") +
           "</td><td class=\"num\">" + Cell(k, "queue_depth") + "</td><td>" + Cell(k, "learning") +
           "</td><td class=\"num\">" + Cell(k, "batches_accepted") + "</td><td class=\"num\">" +
           Cell(k, "batches_duplicate") + "</td><td class=\"num\">" + Cell(k, "batches_rejected") +
           "</td><td class=\"num\">" + Cell(k, "models_failed") + "</td><td>" +
           (Integer(k, "pending_review") > 0 ? VersionLink(skill, Integer(k, "pending_review"))
                                             : std::string("-")) +
           "</td></tr>";
  }
  out +=
      "</table><h2>Recent learning</h2><table id=\"recent\"><tr><th>Skill</th><th>Version"
      "</th><th>Batch</th><th>Batches</th><th>Queued s</th><th>Read s</th><th>Learn s</th>"
      "<th>Metrics s</th><th>Store s</th><th>Publish s</th><th>Total s</th></tr>";
  for (const json& r : Array(s, "recent")) {
    const std::string skill = Text(r, "skill");
    out += "<tr><td>" + SkillLink(skill) + "</td><td>" + VersionLink(skill, Integer(r, "version")) +
           "</td><td>" + Cell(r, "batch") + "</td><td class=\"num\">" + Cell(r, "batches") +
           "</td>";
    for (const char* key :
         {"queued_s", "read_s", "learn_s", "metrics_s", "store_s", "publish_s", "total_s"}) {
      out += "<td class=\"num\">" + Cell(r, key) + "</td>";
    }
    out += "</tr>";
  }
  out += "</table>";
  if (!Array(s, "leases").empty()) {
    out +=
        "<h2>Leases (fleet)</h2><table id=\"leases\"><tr><th>Skill</th><th>Daemon</th>"
        "<th>Expires</th></tr>";
    for (const json& l : Array(s, "leases")) {
      out += "<tr><td>" + Cell(l, "skill") + Cell(l, "error") + "</td><td>" + Cell(l, "daemon") +
             "</td><td>" + Cell(l, "expires_at") + "</td></tr>";
    }
    out += "</table>";
  }
  return out;
}

std::string ErrorBody(int http_status, const std::string& what, const std::string& reason) {
  return "<h1>" + Escape(what) + "</h1><div class=\"flash error\" id=\"error\">" + Escape(reason) +
         "</div><p class=\"muted\">HTTP " + std::to_string(http_status) +
         " &middot; <a href=\"/\">back to the skills</a></p>";
}

}  // namespace attractor::web
