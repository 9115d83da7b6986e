#include "net/health.h"

#include <algorithm>
#include <cstddef>
#include <iterator>

#include "net/wire.h"

namespace mcil::net {

bool PeerTable::admit(std::string_view sender, Clock::time_point now) {
  if (peers_.size() < kMaxPeers || peers_.find(sender) != peers_.end()) return true;
  // full: forget the peer silent longest, if it is dead
  auto oldest = peers_.begin();
  for (auto it = peers_.begin(); it != peers_.end(); ++it)
    if (it->second.last < oldest->second.last) oldest = it;
  if (oldest != peers_.end() && now - oldest->second.last >= timeout_) {
    peers_.erase(oldest);
    return true;
  }
  ++refused_;
  return false;
}

bool PeerTable::heard(std::string_view sender, Clock::time_point now) {
  auto it = peers_.find(sender);
  const bool fresh = it == peers_.end();
  if (fresh) {
    if (!admit(sender, now)) return false;
    it = peers_.emplace(std::string(sender), Peer{}).first;
  }
  it->second.last = now;
  ++it->second.messages;
  return fresh;
}

void PeerTable::describe(std::string_view sender, std::string_view role, uint32_t id) {
  auto it = peers_.find(sender);
  if (it == peers_.end()) return;
  it->second.role = cut_text(role, kMaxNameBytes);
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

NonceTable::Event NonceTable::heard(std::string_view sender, uint64_t nonce, int64_t pid, std::string_view host,
                                    Clock::time_point now, Process* self, Process* other) {
  if (nonce == 0) return Event::kNone;
  auto it = names_.find(sender);
  if (it == names_.end()) {
    if (names_.size() >= kMaxNames) {
      // many names (a flood of made-up senders): forget the silent ones first, then any one.
      for (auto n = names_.begin(); n != names_.end();) {
        bool live = false;
        for (const auto& p : n->second.procs) live = live || now - p.last <= forget_;
        n = live ? std::next(n) : names_.erase(n);
      }
      if (names_.size() >= kMaxNames) names_.erase(names_.begin());
    }
    it = names_.emplace(std::string(sender), Name{}).first;
  }
  Name& name = it->second;
  // processes silent for long are gone (and their pairs with them).
  for (size_t i = 0; i < name.procs.size();) {
    if (name.procs[i].nonce != nonce && now - name.procs[i].last > forget_)
      name.procs.erase(name.procs.begin() + static_cast<std::ptrdiff_t>(i));
    else
      ++i;
  }
  std::erase_if(name.warned, [&](const std::pair<uint64_t, uint64_t>& w) {
    bool a = false, b = false;
    for (const auto& p : name.procs) {
      a = a || p.nonce == w.first;
      b = b || p.nonce == w.second;
    }
    return !(a && b);
  });
  Process* me = nullptr;
  for (auto& p : name.procs)
    if (p.nonce == nonce) me = &p;
  Event ev = Event::kNone;
  if (!me) {
    const Process* before = nullptr;
    for (const auto& p : name.procs)
      if (!before || p.last > before->last) before = &p;
    if (before) {
      if (other) *other = *before;
      ++restarts_;
      ev = Event::kRestart;
    } else {
      ev = Event::kFirst;
    }
    if (name.procs.size() >= kMaxPerName) {  // drop the one heard least recently
      size_t oldest = 0;
      for (size_t i = 1; i < name.procs.size(); ++i)
        if (name.procs[i].last < name.procs[oldest].last) oldest = i;
      name.procs.erase(name.procs.begin() + static_cast<std::ptrdiff_t>(oldest));
    }
    Process p;
    p.nonce = nonce;
    p.first = now;
    name.procs.push_back(std::move(p));
    me = &name.procs.back();
  }
  me->last = now;
  if (pid != 0) me->pid = pid;
  if (!host.empty()) me->host = cut_text(host, kMaxNameBytes);
  if (self) *self = *me;
  if (ev != Event::kNone) return ev;
  // both heard `grace` after the later of the two first appeared: two live processes.
  for (const auto& p : name.procs) {
    if (p.nonce == nonce) continue;
    if (std::min(me->last, p.last) <= std::max(me->first, p.first) + grace_) continue;
    const std::pair<uint64_t, uint64_t> key{std::min(nonce, p.nonce), std::max(nonce, p.nonce)};
    if (std::find(name.warned.begin(), name.warned.end(), key) != name.warned.end()) continue;
    name.warned.push_back(key);
    ++duplicates_;
    if (other) *other = p;
    return Event::kDuplicate;
  }
  return Event::kNone;
}

}  // namespace mcil::net
