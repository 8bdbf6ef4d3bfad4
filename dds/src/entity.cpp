#include "attractor/dds/entity.hpp"

#include <string>

#include "attractor/dds/security.hpp"

namespace attractor::dds {

Entity::Entity(dds_entity_t handle, std::string_view call)
    : handle_(static_cast<dds_entity_t>(Check(handle, call))) {}

Entity& Entity::operator=(Entity&& other) noexcept {
  if (this != &other) {
    if (handle_ > 0) dds_delete(handle_);
    handle_ = std::exchange(other.handle_, 0);
  }
  return *this;
}

Entity::~Entity() {
  // Already deleted (e.g. with its participant): dds_delete reports it and nothing happens.
  if (handle_ > 0) dds_delete(handle_);
}

namespace {

std::string DomainName(dds_domainid_t domain) {
  return domain == DDS_DOMAIN_DEFAULT ? std::string("default") : std::to_string(domain);
}

// Credentials are checked first so that a refusal names the file and the reason in one line
// (Cyclone only returns a code, and logs its reason). Then Cyclone is asked what it runs: a
// configuration that asks for DDS Security and does not get it, or the plain profile where
// security is required, is refused rather than run open.
dds_entity_t CreateParticipant(dds_domainid_t domain, SecurityProfile& profile) {
  CheckCredentials(profile);
  const dds_entity_t participant = dds_create_participant(domain, nullptr, nullptr);
  if (participant < 0 && profile.secured) {
    throw CredentialError("cannot join DDS domain " + DomainName(domain) + " as " +
                          (profile.name.empty() ? std::string("(unknown)") : profile.name) +
                          ": Cyclone DDS refused the secured configuration (" +
                          dds_strretcode(participant) +
                          "; its log line above says why, e.g. permissions or governance not "
                          "signed by the PermissionsCA, or a key that does not match)");
  }
  if (participant < 0) return participant;
  const bool runs_secured = RunsSecured(participant);
  const std::string required = SecurityRequirement();
  if (!runs_secured && (profile.secured || !required.empty())) {
    dds_delete(participant);
    throw CredentialError(
        "DDS Security is " +
        (profile.secured ? std::string("asked for by the configuration")
                         : "required (" + required + ")") +
        " but Cyclone DDS runs this participant of domain " + DomainName(domain) +
        " without it (CYCLONEDDS_URI " + profile.source +
        (profile.secured ? "; is its <Security> element inside a <Domain> of another id?"
                         : "; is its <Security> element missing or inside a comment?") +
        "): refusing to run open; use an identity made by deploy/security/make-identities.sh");
  }
  if (runs_secured && !profile.secured) {
    profile.secured = true;  // configured in a form this process does not read: Cyclone's word
  }
  return participant;
}

}  // namespace

Participant::Created Participant::Create(dds_domainid_t domain) {
  Created created{0, ReadSecurityProfile()};
  created.handle = CreateParticipant(domain, created.profile);
  return created;
}

Participant::Participant(dds_domainid_t domain) : Participant(Create(domain), domain) {}

Participant::Participant(Created created, dds_domainid_t domain)
    : Entity(created.handle, "dds_create_participant(domain " + DomainName(domain) + ")"),
      profile_(std::move(created.profile)) {}

dds_domainid_t Participant::domain_id() const {
  dds_domainid_t id = 0;
  Check(dds_get_domainid(handle(), &id), "dds_get_domainid");
  return id;
}

namespace internal {

dds_entity_t CreateWriter(dds_entity_t participant, dds_entity_t topic, const Qos& qos) {
  return dds_create_writer(participant, topic, qos.get(), nullptr);
}

dds_entity_t CreateReader(dds_entity_t participant, dds_entity_t topic, const Qos& qos) {
  return dds_create_reader(participant, topic, qos.get(), nullptr);
}

bool WaitForAcks(dds_entity_t writer, std::chrono::nanoseconds timeout) {
  return dds_wait_for_acks(writer, timeout.count()) == DDS_RETCODE_OK;
}

std::uint32_t MatchedReaders(dds_entity_t writer) {
  dds_publication_matched_status_t status{};
  Check(dds_get_publication_matched_status(writer, &status), "dds_get_publication_matched_status");
  return status.current_count;
}

std::uint32_t MatchedWriters(dds_entity_t reader) {
  dds_subscription_matched_status_t status{};
  Check(dds_get_subscription_matched_status(reader, &status),
        "dds_get_subscription_matched_status");
  return status.current_count;
}

MatchedStatus PublicationMatched(dds_entity_t writer, std::string_view topic) {
  dds_publication_matched_status_t status{};
  Check(dds_get_publication_matched_status(writer, &status),
        "dds_get_publication_matched_status(" + std::string(topic) + ")");
  return {status.total_count, status.total_count_change, status.current_count,
          status.current_count_change};
}

MatchedStatus SubscriptionMatched(dds_entity_t reader, std::string_view topic) {
  dds_subscription_matched_status_t status{};
  Check(dds_get_subscription_matched_status(reader, &status),
        "dds_get_subscription_matched_status(" + std::string(topic) + ")");
  return {status.total_count, status.total_count_change, status.current_count,
          status.current_count_change};
}

std::optional<std::string> WriterPartition(dds_entity_t reader, dds_instance_handle_t publication) {
  dds_builtintopic_endpoint_t* endpoint = dds_get_matched_publication_data(reader, publication);
  if (endpoint == nullptr) return std::nullopt;
  std::string partition;
  std::uint32_t n = 0;
  char** names = nullptr;
  if (endpoint->qos != nullptr && dds_qget_partition(endpoint->qos, &n, &names) && n > 0) {
    partition = names[0];
  }
  for (std::uint32_t i = 0; i < n; ++i) dds_free(names[i]);
  dds_free(names);
  dds_builtintopic_free_endpoint(endpoint);
  return partition;
}

void SetStatusMask(dds_entity_t entity, std::uint32_t mask, std::string_view topic) {
  Check(dds_set_status_mask(entity, mask), "dds_set_status_mask(" + std::string(topic) + ")");
}

std::vector<std::pair<void*, dds_sample_info_t>> Take(dds_entity_t reader_or_condition,
                                                      const dds_topic_descriptor_t* desc,
                                                      std::size_t max, std::string_view topic) {
  if (max == 0) max = 1;
  // Non-null buffers: Cyclone deserialises into them (allocating strings and sequences), so
  // every sample is owned by the caller, not loaned.
  std::vector<void*> buffers(max);
  for (auto& b : buffers) b = dds_alloc(desc->m_size);  // zero-filled
  std::vector<dds_sample_info_t> infos(max);
  const dds_return_t n = dds_take(reader_or_condition, buffers.data(), infos.data(), max,
                                  static_cast<std::uint32_t>(max));
  const std::size_t taken = n > 0 ? static_cast<std::size_t>(n) : 0;
  std::vector<std::pair<void*, dds_sample_info_t>> out;
  out.reserve(taken);
  for (std::size_t i = 0; i < buffers.size(); ++i) {
    if (i < taken) {
      out.emplace_back(buffers[i], infos[i]);
    } else {
      dds_sample_free(buffers[i], desc, DDS_FREE_ALL);
    }
  }
  if (n < 0) {
    for (auto& [ptr, info] : out) dds_sample_free(ptr, desc, DDS_FREE_ALL);
    Check(n, "dds_take(" + std::string(topic) + ")");
  }
  return out;
}

}  // namespace internal
}  // namespace attractor::dds
