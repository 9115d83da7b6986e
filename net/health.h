// who is alive: a table of peers (loaders, evaluators, learner) and when each was last heard,
// fed by every message a socket receives (hellos, heartbeats, batches, results).
#pragma once
#include <chrono>
#include <cstdint>
#include <map>
#include <string>
#include <string_view>
#include <vector>

#include "proto/messages.pb.h"

namespace mcil::net {

// Bounded: at most kMaxPeers names. A new name when the table is full takes the place of the peer
// silent longest if that one is dead (silent for the timeout); if every peer is alive it is
// refused (admit() false, counted in refused()), so a flood of made-up names cannot grow it.
class PeerTable {
 public:
  using Clock = std::chrono::steady_clock;
  static constexpr size_t kMaxPeers = 256;
  explicit PeerTable(int timeout_ms) : timeout_(std::chrono::milliseconds(timeout_ms)) {}

  // whether a message from `sender` may be taken: a known sender, or room for a new one (made by
  // forgetting a dead peer when full). false: refused, counted in refused().
  bool admit(std::string_view sender, Clock::time_point now = Clock::now());
  // any message from `sender`; returns true if the sender was not known (a new or restarted peer).
  // A new sender that admit() refuses is not added (returns false).
  bool heard(std::string_view sender, Clock::time_point now = Clock::now());
  // role and id from a Hello/Heartbeat (the role cut to kMaxNameBytes).
  void describe(std::string_view sender, std::string_view role, uint32_t id);
  bool alive(std::string_view sender, Clock::time_point now = Clock::now()) const;
  int alive_count(Clock::time_point now = Clock::now()) const;
  // every peer, dead ones too until they have been silent for 10 timeouts (then forgotten).
  std::vector<proto::PeerStatus> snapshot(Clock::time_point now = Clock::now());
  size_t size() const { return peers_.size(); }
  uint64_t refused() const { return refused_; }  // new names refused while the table was full

 private:
  struct Peer {
    std::string role;
    uint32_t id = 0;
    Clock::time_point last;
    uint64_t messages = 0;
  };
  Clock::duration timeout_;
  std::map<std::string, Peer, std::less<>> peers_;
  uint64_t refused_ = 0;
};

// which process speaks under each sender name, told apart by the restart nonce every process
// sends (net::process_nonce, in Hello/Heartbeat/Batch). A new nonce under a known name is a
// restart (Slurm restarts a loader with the same id); two nonces of one name that are both heard
// more than `grace` after the later of them first appeared are two live processes with one name
// (two loaders given one --loader-id). The grace keeps a restart's last in-flight messages,
// drained after the new process's first, from reading as a second live process. Bounded: a
// process silent for `forget` is dropped, at most kMaxPerName per name and kMaxNames names.
class NonceTable {
 public:
  using Clock = std::chrono::steady_clock;
  static constexpr size_t kMaxPerName = 8;
  static constexpr size_t kMaxNames = 4096;
  struct Process {
    uint64_t nonce = 0;
    int64_t pid = 0;   // from its Hello; 0 until one is heard
    std::string host;  // from its Hello
    Clock::time_point first, last;
  };
  enum class Event {
    kNone,       // a known process, or a message without a nonce
    kFirst,      // the first process heard under this name
    kRestart,    // a new process under a known name (`other`: the one heard last before it)
    kDuplicate,  // `self` and `other` are both alive; reported once per pair
  };
  NonceTable(Clock::duration grace, Clock::duration forget) : grace_(grace), forget_(forget) {}

  // a message from `sender` with `nonce` (0: none; ignored) and, from a Hello, its pid and host
  // (0 / "" otherwise). Fills *self and, for kRestart and kDuplicate, *other.
  Event heard(std::string_view sender, uint64_t nonce, int64_t pid, std::string_view host, Clock::time_point now,
              Process* self, Process* other);
  uint64_t restarts() const { return restarts_; }
  uint64_t duplicates() const { return duplicates_; }  // pairs of one name found alive together
  size_t size() const { return names_.size(); }

 private:
  struct Name {
    std::vector<Process> procs;
    std::vector<std::pair<uint64_t, uint64_t>> warned;  // (smaller, larger) nonce pairs reported
  };
  Clock::duration grace_, forget_;
  std::map<std::string, Name, std::less<>> names_;
  uint64_t restarts_ = 0, duplicates_ = 0;
};

}  // namespace mcil::net
