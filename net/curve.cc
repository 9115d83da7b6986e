#include "net/curve.h"

#include <sys/stat.h>

#include <cctype>
#include <cstring>
#include <filesystem>
#include <iterator>
#include <system_error>
#include <utility>
#include <vector>
#include <zmq_addon.hpp>

#include "common/atomic_file.h"
#include "common/log.h"
#include "net/socket_util.h"
#include "net/wire.h"

namespace mcil::net {

namespace fs = std::filesystem;

namespace {

constexpr ChannelRoles kChannels[kChannelCount] = {
    {"batch", "mcil-batch", "learner", "loader"},
    {"params", "mcil-params", "learner", "evaluator"},
    {"metrics", "mcil-metrics", "dashboard", "learner"},
    {"results", "mcil-results", "dashboard", "evaluator"},
};

// a key directory of the layout before per-role keys (one client pair for every process).
bool old_layout(const fs::path& dir) {
  std::error_code ec;
  return fs::exists(dir / "client.pub", ec) || fs::exists(dir / "server.pub", ec);
}

// one z85 key from a file: 40 characters, surrounding whitespace ignored, decodable.
std::string read_key(const fs::path& p) {
  std::string s;
  try {
    s = read_file(p.string());
  } catch (const std::exception& e) {
    std::string hint =
        " (net.curve_key_dir must hold <role>.secret for this process's role and <role>.pub of the "
        "roles it talks to, as written by `mcil net-keygen --dir " +
        p.parent_path().string() + "`)";
    if (old_layout(p.parent_path()))
      hint =
          " (this key directory has the old layout, one client key for every role: server.* and client.*; "
          "write per-role keys with `mcil net-keygen --dir " +
          p.parent_path().string() + "` and give them to every process)";
    throw KeyError("CURVE key " + p.string() + ": " + e.what() + hint);
  }
  while (!s.empty() && std::isspace(static_cast<unsigned char>(s.back()))) s.pop_back();
  while (!s.empty() && std::isspace(static_cast<unsigned char>(s.front()))) s.erase(s.begin());
  uint8_t raw[32];
  if (s.size() != 40 || !zmq_z85_decode(raw, s.c_str()))
    throw KeyError("CURVE key " + p.string() + " is not a 40-character z85 key (made by `mcil net-keygen`)");
  return s;
}

// the public key that belongs to a z85 secret key.
std::string public_of(const std::string& secret, const fs::path& from) {
  char pub[41] = {0};
  if (zmq_curve_public(pub, secret.c_str()) != 0)
    throw KeyError("CURVE: cannot derive the public key of " + from.string() + ": " + zmq_strerror(zmq_errno()) +
                   " (libzmq built without CURVE?)");
  return pub;
}

fs::path dir_of(const proto::NetConfig& n) { return fs::path(n.curve_key_dir()); }

// <role>.pub and every further <role>.<name>.pub of `dir`.
std::set<std::string> role_keys(const fs::path& dir, const std::string& role) {
  std::set<std::string> keys{read_key(dir / (role + ".pub"))};
  const std::string prefix = role + ".", suffix = ".pub";
  std::error_code ec;
  for (const auto& e : fs::directory_iterator(dir, ec)) {
    const std::string name = e.path().filename().string();
    if (name.size() > prefix.size() + suffix.size() && name.compare(0, prefix.size(), prefix) == 0 &&
        name.compare(name.size() - suffix.size(), suffix.size(), suffix) == 0 && e.is_regular_file(ec))
      keys.insert(read_key(e.path()));
  }
  return keys;
}

}  // namespace

const ChannelRoles& channel_roles(Channel c) { return kChannels[static_cast<int>(c)]; }

ServerGate::ServerGate(zmq::context_t& ctx, const proto::NetConfig& n, std::initializer_list<Channel> channels)
    : ctx_(ctx), curve_(!n.curve_key_dir().empty()), max_connections_(n.max_connections()) {
  for (Channel c : channels) {
    Served& s = served_[static_cast<int>(c)];
    s.on = true;
    if (!curve_) continue;
    const ChannelRoles& r = channel_roles(c);
    s.secret = read_key(dir_of(n) / (std::string(r.server) + ".secret"));
    s.allowed = role_keys(dir_of(n), r.client);
  }
  // the ZAP endpoint must exist before a CURVE socket of this context binds, or libzmq admits all.
  zap_ = zmq::socket_t(ctx, zmq::socket_type::rep);
  zap_.set(zmq::sockopt::linger, 0);
  zap_.bind("inproc://zeromq.zap.01");
  thread_ = std::thread([this] { run(); });
}

ServerGate::~ServerGate() {
  stop_ = true;
  if (thread_.joinable()) thread_.join();
}

void ServerGate::apply(zmq::socket_t& s, Channel c) {
  const int ci = static_cast<int>(c);
  const Served& sv = served_[ci];
  if (!sv.on)
    throw NetError(std::string("the ") + channel_roles(c).name +
                   " socket is not one of this gate's (a ServerGate made for other sockets)");
  // the domain makes libzmq ask the ZAP handler for every handshake, the NULL mechanism's too.
  s.set(zmq::sockopt::zap_domain, channel_roles(c).domain);
  s.set(zmq::sockopt::handshake_ivl, kHandshakeMs);
  if (curve_) {
    s.set(zmq::sockopt::curve_server, 1);
    s.set(zmq::sockopt::curve_secretkey, sv.secret);
  }
  const std::string ep = std::string("inproc://mcil-gate-monitor-") + channel_roles(c).name;
  if (zmq_socket_monitor(s.handle(), ep.c_str(), ZMQ_EVENT_ACCEPTED | ZMQ_EVENT_DISCONNECTED) != 0)
    throw NetError("cannot monitor the " + std::string(channel_roles(c).name) +
                   " socket's connections: " + zmq_strerror(zmq_errno()));
  Monitor m{c, zmq::socket_t(ctx_, zmq::socket_type::pair)};
  m.pair.set(zmq::sockopt::linger, 0);
  m.pair.set(zmq::sockopt::rcvhwm, 0);  // no event is dropped: a lost disconnect would leak a place
  m.pair.connect(ep);
  std::lock_guard<std::mutex> l(mu_);
  added_.push_back(std::move(m));
}

// takes every connection event queued so far. A connection's ACCEPTED event is sent before its
// handshake starts, so a ZAP request that follows a drain finds its connection's fd recorded.
void ServerGate::drain_monitors() {
  {
    std::lock_guard<std::mutex> l(mu_);
    for (Monitor& m : added_) monitors_.push_back(std::move(m));
    added_.clear();
  }
  const auto now = Clock::now();
  for (Monitor& m : monitors_) {
    const int ci = static_cast<int>(m.channel);
    std::vector<zmq::message_t> ev;
    while (true) {
      ev.clear();
      if (!zmq::recv_multipart(m.pair, std::back_inserter(ev), zmq::recv_flags::dontwait)) break;
      if (ev.empty() || ev[0].size() != 6) continue;
      uint16_t event;
      uint32_t fd;  // the connection's fd, for both events
      std::memcpy(&event, ev[0].data(), 2);
      std::memcpy(&fd, static_cast<const char*>(ev[0].data()) + 2, 4);
      if (event == ZMQ_EVENT_ACCEPTED) open_[ci][static_cast<int>(fd)] = now;
      if (event == ZMQ_EVENT_DISCONNECTED) open_[ci].erase(static_cast<int>(fd));
    }
    admitted_count_[ci] = admitted(ci, now);
  }
}

size_t ServerGate::admitted(int ci, Clock::time_point now) {
  const auto counted_after = std::chrono::milliseconds(kCountedAfterMs);
  auto& recent = admissions_[ci];
  while (!recent.empty() && now - recent.front() > counted_after) recent.pop_front();
  size_t old = 0;
  for (const auto& [fd, since] : open_[ci]) old += now - since > counted_after;
  return old + recent.size();
}

std::pair<const char*, std::string> ServerGate::decide(const std::vector<zmq::message_t>& req) {
  // ZAP 1.0 request: version, request id, domain, address, identity, mechanism, credentials...
  if (req.size() < 6) return {"400", "malformed ZAP request"};
  int ci = -1;
  for (int c = 0; c < kChannelCount; ++c)
    if (served_[c].on && req[2].to_string_view() == kChannels[c].domain) ci = c;
  if (ci < 0) {
    ++refused_;
    if (logged_.size() < 1000 && logged_.insert("domain " + req[2].to_string()).second)
      MCIL_LOG(warn) << "refused a client from " << req[3].to_string_view() << " on ZAP domain '"
                     << cut_text(req[2].to_string(), 64) << "', which no socket here serves";
    return {"400", "unknown ZAP domain"};
  }
  const ChannelRoles& roles = kChannels[ci];
  const std::string_view mechanism = req[5].to_string_view();
  if (curve_) {
    if (mechanism != "CURVE" || req.size() < 7 || req[6].size() != 32) return {"400", "malformed ZAP request"};
    char z85[41] = {0};
    zmq_z85_encode(z85, static_cast<const uint8_t*>(req[6].data()), 32);
    if (served_[ci].allowed.count(z85) == 0) {
      ++refused_;
      // say so once per key (at most 1000 keys): a client may be refused many times.
      if (logged_.size() < 1000 && logged_.insert(z85).second) {
        ++refused_keys_;
        MCIL_LOG(warn) << "CURVE: refused a client of the " << roles.name << " socket from " << req[3].to_string_view()
                       << " with key " << z85 << ": only " << roles.client << " keys are admitted there (a "
                       << roles.client << " key of its own goes in net.curve_key_dir/" << roles.client
                       << ".<name>.pub)";
      }
      return {"400", std::string("client key is not a ") + roles.client + " key"};
    }
  } else if (mechanism != "NULL") {
    return {"400", "malformed ZAP request"};
  }
  drain_monitors();
  const auto now = Clock::now();
  const size_t in = admitted(ci, now);
  if (in >= static_cast<size_t>(max_connections_)) {
    ++over_cap_;
    ++cap_unlogged_;
    if (now >= next_cap_log_) {
      MCIL_LOG(warn) << "refused " << cap_unlogged_ << " handshake(s) on the " << roles.name
                     << " socket (the latest from " << req[3].to_string_view() << "): " << in
                     << " connections are in, net.max_connections is " << max_connections_
                     << " (a refused client tries again every ~" << kHandshakeMs / 1000
                     << " s; at most one such line a minute)";
      cap_unlogged_ = 0;
      next_cap_log_ = now + std::chrono::minutes(1);
    }
    return {"300", "too many connections"};
  }
  admissions_[ci].push_back(now);
  admitted_count_[ci] = in + 1;
  return {"200", "OK"};
}

void ServerGate::run() {
  std::vector<zmq::message_t> req;
  while (!stop_) {
    // the monitors are drained on every wake-up too, so a quiet gate's counts stay current.
    zmq::pollitem_t item{zap_.handle(), 0, ZMQ_POLLIN, 0};
    poll_items(&item, 1, 50);
    drain_monitors();
    if (!(item.revents & ZMQ_POLLIN)) continue;
    req.clear();
    if (!zmq::recv_multipart(zap_, std::back_inserter(req), zmq::recv_flags::dontwait)) continue;
    const auto [status, why] = decide(req);
    const std::string id = req.size() >= 2 ? req[1].to_string() : "";
    zap_.send(zmq::str_buffer("1.0"), zmq::send_flags::sndmore);
    zap_.send(zmq::buffer(id), zmq::send_flags::sndmore);
    zap_.send(zmq::buffer(std::string(status)), zmq::send_flags::sndmore);
    zap_.send(zmq::buffer(why), zmq::send_flags::sndmore);
    zap_.send(zmq::str_buffer(""), zmq::send_flags::sndmore);
    zap_.send(zmq::str_buffer(""));
  }
  monitors_.clear();
  {
    std::lock_guard<std::mutex> l(mu_);
    added_.clear();
  }
  zap_.close();
}

void curve_client(zmq::socket_t& s, const proto::NetConfig& n, Channel c) {
  if (n.curve_key_dir().empty()) return;
  const auto dir = dir_of(n);
  const ChannelRoles& r = channel_roles(c);
  const fs::path secret_file = dir / (std::string(r.client) + ".secret");
  const std::string secret = read_key(secret_file);
  s.set(zmq::sockopt::curve_serverkey, read_key(dir / (std::string(r.server) + ".pub")));
  s.set(zmq::sockopt::curve_publickey, public_of(secret, secret_file));
  s.set(zmq::sockopt::curve_secretkey, secret);
}

void curve_keygen(const std::string& dir) {
  std::error_code ec;
  fs::create_directories(dir, ec);
  if (ec) throw NetError("cannot create the CURVE key directory " + dir + ": " + ec.message());
  // nobody but the user may enter it, whatever it was before
  fs::permissions(dir, fs::perms::owner_all, fs::perm_options::replace, ec);
  if (ec) throw NetError("cannot make the CURVE key directory " + dir + " private (mode 0700): " + ec.message());
  const mode_t old = umask(077);  // no key file is readable by others, not even briefly
  try {
    for (const char* role : kKeyRoles) {
      char pub[41], sec[41];
      if (zmq_curve_keypair(pub, sec) != 0)
        throw NetError(std::string("zmq_curve_keypair failed: ") + zmq_strerror(zmq_errno()) +
                       " (libzmq built without CURVE?)");
      const std::string base = (fs::path(dir) / role).string();
      const std::pair<std::string, std::string> files[] = {{base + ".secret", sec}, {base + ".pub", pub}};
      for (const auto& [file, key] : files) {
        write_file_atomic(file, key + "\n");
        fs::permissions(file, fs::perms::owner_read | fs::perms::owner_write, fs::perm_options::replace, ec);
        if (ec) throw NetError("cannot make " + file + " private (mode 0600): " + ec.message());
      }
    }
  } catch (...) {
    umask(old);
    throw;
  }
  umask(old);
}

}  // namespace mcil::net
