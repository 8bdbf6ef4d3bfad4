#pragma once
/// @file entity.hpp
/// RAII over Cyclone DDS entities: Participant, Topic<T>, Writer<T>, Reader<T>.
///
/// Every wrapper owns one entity handle and deletes it (dds_delete) when destroyed; they are
/// move-only. Deleting a participant deletes its children in Cyclone, so a Writer that outlives
/// its Participant holds a dead handle: its destructor is then a no-op and its calls throw
/// DdsError (bad parameter / already deleted). Keep the participant alive longest.
///
/// T is an idlc-generated C struct with a TopicTraits<T> specialisation (qos.hpp).
/// Thread safety: Cyclone's C API is thread safe; the wrappers add no state of their own beyond
/// the handle, so distinct threads may use one Writer/Reader concurrently.
/// Errors: every failing Cyclone call throws DdsError (error.hpp) naming the call.

#include <dds/dds.h>

#include <chrono>
#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "attractor/dds/error.hpp"
#include "attractor/dds/qos.hpp"
#include "attractor/dds/security.hpp"

namespace attractor::dds {

/// Owns one DDS entity handle (> 0); 0 after a move.
class Entity {
 public:
  Entity(const Entity&) = delete;
  Entity& operator=(const Entity&) = delete;
  Entity(Entity&& other) noexcept : handle_(std::exchange(other.handle_, 0)) {}
  Entity& operator=(Entity&& other) noexcept;
  ~Entity();

  dds_entity_t handle() const { return handle_; }

 protected:
  /// Takes ownership of `handle`; throws DdsError naming `call` when it is negative.
  Entity(dds_entity_t handle, std::string_view call);

 private:
  dds_entity_t handle_;
};

/// A domain participant. The domain's configuration comes from the CYCLONEDDS_URI environment
/// variable (a file URI or inline XML), read by Cyclone when the first participant of a domain
/// is created in the process; see deploy/cyclonedds-loopback.xml.
class Participant : public Entity {
 public:
  /// `domain` in [0, 232] or DDS_DOMAIN_DEFAULT (the configuration's default, normally 0).
  /// Throws CredentialError when the credentials are refused (CheckCredentials), when the
  /// configuration asks for DDS Security and Cyclone does not run it, or when security is
  /// required (RequireSecurity) and the participant runs plain.
  explicit Participant(dds_domainid_t domain = DDS_DOMAIN_DEFAULT);
  dds_domainid_t domain_id() const;
  /// The profile this participant runs under: `secured` is what Cyclone runs (RunsSecured).
  const SecurityProfile& profile() const { return profile_; }

 private:
  struct Created {
    dds_entity_t handle;
    SecurityProfile profile;
  };
  static Created Create(dds_domainid_t domain);
  Participant(Created created, dds_domainid_t domain);

  SecurityProfile profile_;
};

/// A topic of type T. Defaults: TopicTraits<T>::kName and TopicTraits<T>::MakeQos().
template <typename T>
class Topic : public Entity {
 public:
  explicit Topic(const Participant& participant, std::string_view name = TopicTraits<T>::kName,
                 const Qos& qos = TopicTraits<T>::MakeQos())
      : Entity(dds_create_topic(participant.handle(), TopicTraits<T>::Descriptor(),
                                std::string(name).c_str(), qos.get(), nullptr),
               "dds_create_topic(" + std::string(name) + ")"),
        name_(name) {}

  const std::string& name() const { return name_; }

 private:
  std::string name_;
};

/// A publication-matched (writer) or subscription-matched (reader) status: the peers matched
/// with one writer or reader. The *_change fields count since the previous read of the status;
/// reading it resets them and clears the status's "changed" flag (which a WaitSet holding the
/// writer or reader waits for, see EnableMatchedStatus()).
struct MatchedStatus {
  std::uint32_t total_count = 0;          ///< Peers ever matched.
  std::int32_t total_count_change = 0;    ///< New matches since the previous read.
  std::uint32_t current_count = 0;        ///< Peers matched now.
  std::int32_t current_count_change = 0;  ///< Change of current_count since the previous read.
};

namespace internal {
/// Writer/reader plumbing shared by all T (entity.cpp).
dds_entity_t CreateWriter(dds_entity_t participant, dds_entity_t topic, const Qos& qos);
dds_entity_t CreateReader(dds_entity_t participant, dds_entity_t topic, const Qos& qos);
/// dds_wait_for_acks; true when every matched reader acknowledged within `timeout`.
bool WaitForAcks(dds_entity_t writer, std::chrono::nanoseconds timeout);
/// current_count of the publication / subscription matched status.
std::uint32_t MatchedReaders(dds_entity_t writer);
std::uint32_t MatchedWriters(dds_entity_t reader);
/// Read (and reset) the matched status; errors name the call and `topic`.
MatchedStatus PublicationMatched(dds_entity_t writer, std::string_view topic);
MatchedStatus SubscriptionMatched(dds_entity_t reader, std::string_view topic);
/// The (first) partition of the matched writer `publication` of `reader` (a sample's
/// info.publication_handle): "" when it has none, nullopt when it is no longer matched.
std::optional<std::string> WriterPartition(dds_entity_t reader, dds_instance_handle_t publication);
/// dds_set_status_mask(entity, mask); errors name the call and `topic`.
void SetStatusMask(dds_entity_t entity, std::uint32_t mask, std::string_view topic);
/// Takes up to `max` samples into freshly allocated memory; the caller owns each returned
/// pointer (free with dds_sample_free(ptr, desc, DDS_FREE_ALL)).
std::vector<std::pair<void*, dds_sample_info_t>> Take(dds_entity_t reader_or_condition,
                                                      const dds_topic_descriptor_t* desc,
                                                      std::size_t max, std::string_view topic);
}  // namespace internal

/// Publishes samples of T. The sample passed to Write() is only read: its strings and
/// sequences may point into caller-owned memory (see sequence.hpp).
template <typename T>
class Writer : public Entity {
 public:
  /// QoS: TopicTraits<T>::MakeQos() unless given.
  Writer(const Participant& participant, const Topic<T>& topic)
      : Writer(participant, topic, TopicTraits<T>::MakeQos()) {}
  Writer(const Participant& participant, const Topic<T>& topic, const Qos& qos)
      : Entity(internal::CreateWriter(participant.handle(), topic.handle(), qos),
               "dds_create_writer(" + topic.name() + ")"),
        topic_name_(topic.name()) {}

  /// Blocks at most kMaxBlockingTime (reliable, history full); throws DdsError on failure.
  void Write(const T& sample) const { Check(dds_write(handle(), &sample), Call("dds_write")); }
  /// Marks the instance with the key of `sample` as disposed (readers see NOT_ALIVE_DISPOSED).
  void Dispose(const T& sample) const {
    Check(dds_dispose(handle(), &sample), Call("dds_dispose"));
  }
  /// Stops writing the instance with the key of `sample`; its latched sample is dropped.
  void Unregister(const T& sample) const {
    Check(dds_unregister_instance(handle(), &sample), Call("dds_unregister_instance"));
  }
  /// Readers currently matched (publication-matched current_count). Reads the status, so it
  /// resets the *_change counters as PublicationMatched() does.
  std::uint32_t MatchedReaders() const { return internal::MatchedReaders(handle()); }
  /// Waits until every matched reliable reader acknowledged everything written, or `timeout`;
  /// true when they did. Thread safe; a deleted writer returns false.
  bool WaitForAcks(std::chrono::nanoseconds timeout) const {
    return internal::WaitForAcks(handle(), timeout);
  }
  /// The publication-matched status; reading it resets its *_change fields (MatchedStatus).
  MatchedStatus PublicationMatched() const {
    return internal::PublicationMatched(handle(), topic_name_);
  }
  /// Sets the writer's status mask to the publication-matched status alone, so that a WaitSet
  /// holding the writer (WaitSet::Attach) wakes when a reader matches or unmatches, until the
  /// status is read (PublicationMatched()). Other statuses no longer trigger it.
  void EnableMatchedStatus() const {
    internal::SetStatusMask(handle(), DDS_PUBLICATION_MATCHED_STATUS, topic_name_);
  }

 private:
  std::string Call(std::string_view what) const {
    return std::string(what) + "(" + topic_name_ + ")";
  }
  std::string topic_name_;
};

/// A received sample: owns a deep copy of the data (strings and sequences included) and its
/// sample info. For info().valid_data == false (dispose / unregister notices) only the key
/// fields of data() are meaningful.
template <typename T>
class Sample {
 public:
  Sample(T* data, const dds_sample_info_t& info) : data_(data), info_(info) {}

  const T& data() const { return *data_; }
  T& data() { return *data_; }
  const dds_sample_info_t& info() const { return info_; }
  bool valid_data() const { return info_.valid_data; }

 private:
  struct Free {
    void operator()(T* p) const { dds_sample_free(p, TopicTraits<T>::Descriptor(), DDS_FREE_ALL); }
  };
  std::unique_ptr<T, Free> data_;
  dds_sample_info_t info_;
};

/// Receives samples of T.
template <typename T>
class Reader : public Entity {
 public:
  /// QoS: TopicTraits<T>::MakeQos() unless given.
  Reader(const Participant& participant, const Topic<T>& topic)
      : Reader(participant, topic, TopicTraits<T>::MakeQos()) {}
  Reader(const Participant& participant, const Topic<T>& topic, const Qos& qos)
      : Entity(internal::CreateReader(participant.handle(), topic.handle(), qos),
               "dds_create_reader(" + topic.name() + ")"),
        topic_name_(topic.name()) {}

  /// Removes up to `max` (>= 1) samples from the reader's cache and returns them, oldest
  /// first per instance; empty when there are none. Never blocks (wait with waitset.hpp).
  std::vector<Sample<T>> Take(std::size_t max = 32) const {
    auto taken = internal::Take(handle(), TopicTraits<T>::Descriptor(), max, topic_name_);
    std::vector<Sample<T>> out;
    out.reserve(taken.size());
    for (auto& [ptr, info] : taken) out.emplace_back(static_cast<T*>(ptr), info);
    return out;
  }
  /// Writers currently matched (subscription-matched current_count). Reads the status, so it
  /// resets the *_change counters as SubscriptionMatched() does.
  std::uint32_t MatchedWriters() const { return internal::MatchedWriters(handle()); }
  /// The subscription-matched status; reading it resets its *_change fields (MatchedStatus).
  MatchedStatus SubscriptionMatched() const {
    return internal::SubscriptionMatched(handle(), topic_name_);
  }
  /// Sets the reader's status mask to the subscription-matched status alone, so that a WaitSet
  /// holding the reader (WaitSet::Attach) wakes when a writer matches or unmatches, until the
  /// status is read (SubscriptionMatched()). Other statuses no longer trigger it.
  void EnableMatchedStatus() const {
    internal::SetStatusMask(handle(), DDS_SUBSCRIPTION_MATCHED_STATUS, topic_name_);
  }

  /// The partition of the writer that sent `sample` (see internal::WriterPartition): with
  /// DDS Security, what its signed permissions allowed it to write.
  std::optional<std::string> WriterPartition(const Sample<T>& sample) const {
    return internal::WriterPartition(handle(), sample.info().publication_handle);
  }

  const std::string& topic_name() const { return topic_name_; }

 private:
  std::string topic_name_;
};

}  // namespace attractor::dds
