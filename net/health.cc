#include "net/health.h"

namespace mcil::net {

bool PeerTable::heard(std::string_view sender, Clock::time_point now) {
  auto it = peers_.find(sender);
  const bool fresh = it == peers_.end();
  if (fresh) it = peers_.emplace(std::string(sender), Peer{}).first;
  it->second.last = now;
  ++it->second.messages;
  return fresh;
}

void PeerTable::describe(std::string_view sender, std::string_view role, uint32_t id) {
  auto it = peers_.find(sender);
  if (it == peers_.end()) return;
  it->second.role = role;
  it->second.id = id;
}

bool PeerTable::alive(std::string_view sender, Clock::time_point now) const {
  auto it = peers_.find(sender);
  return it != peers_.end() && now - it->second.last < timeout_;
}

int PeerTable::alive_count(Clock::time_point now) const {
  int n = 0;
  for (auto& [name, p] : peers_) n += now - p.last < timeout_;
  return n;
}

std::vector<proto::PeerStatus> PeerTable::snapshot(Clock::time_point now) {
  std::vector<proto::PeerStatus> out;
  for (auto it = peers_.begin(); it != peers_.end();) {
    if (now - it->second.last > 10 * timeout_) {
      it = peers_.erase(it);
      continue;
    }
    proto::PeerStatus s;
    s.set_sender(it->first);
    s.set_role(it->second.role);
    s.set_id(it->second.id);
    s.set_last_heard_ms_ago(std::chrono::duration_cast<std::chrono::milliseconds>(now - it->second.last).count());
    s.set_messages(it->second.messages);
    s.set_alive(now - it->second.last < timeout_);
    out.push_back(std::move(s));
    ++it;
  }
  return out;
}

}  // namespace mcil::net
