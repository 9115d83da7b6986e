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

class PeerTable {
 public:
  using Clock = std::chrono::steady_clock;
  explicit PeerTable(int timeout_ms) : timeout_(std::chrono::milliseconds(timeout_ms)) {}

  // any message from `sender`; returns true if the sender was not known (a new or restarted peer).
  bool heard(std::string_view sender, Clock::time_point now = Clock::now());
  // role and id from a Hello/Heartbeat.
  void describe(std::string_view sender, std::string_view role, uint32_t id);
  bool alive(std::string_view sender, Clock::time_point now = Clock::now()) const;
  int alive_count(Clock::time_point now = Clock::now()) const;
  // every peer, dead ones too until they have been silent for 10 timeouts (then forgotten).
  std::vector<proto::PeerStatus> snapshot(Clock::time_point now = Clock::now());
  size_t size() const { return peers_.size(); }

 private:
  struct Peer {
    std::string role;
    uint32_t id = 0;
    Clock::time_point last;
    uint64_t messages = 0;
  };
  Clock::duration timeout_;
  std::map<std::string, Peer, std::less<>> peers_;
};

}  // namespace mcil::net
