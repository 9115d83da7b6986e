#include "net/curve.h"

#include <sys/stat.h>

#include <cctype>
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
    std::string hint = " (net.curve_key_dir must hold <role>.secret for this process's role and <role>.pub of the "
                       "roles it talks to, as written by `mcil net-keygen --dir " +
                       p.parent_path().string() + "`)";
    if (old_layout(p.parent_path()))
      hint = " (this key directory has the old layout, one client key for every role: server.* and client.*; "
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

CurveServer::CurveServer(zmq::context_t& ctx, const proto::NetConfig& n, std::initializer_list<Channel> channels) {
  if (n.curve_key_dir().empty()) return;
  const auto dir = dir_of(n);
  for (Channel c : channels) {
    const ChannelRoles& r = channel_roles(c);
    Served& s = served_[static_cast<int>(c)];
    s.secret = read_key(dir / (std::string(r.server) + ".secret"));
    s.allowed = role_keys(dir, r.client);
    s.on = true;
  }
  // the ZAP endpoint must exist before a CURVE socket of this context binds, or libzmq admits all.
  zap_ = zmq::socket_t(ctx, zmq::socket_type::rep);
  zap_.set(zmq::sockopt::linger, 0);
  zap_.bind("inproc://zeromq.zap.01");
  enabled_ = true;
  thread_ = std::thread([this] { run(); });
}

CurveServer::~CurveServer() {
  stop_ = true;
  if (thread_.joinable()) thread_.join();
}

void CurveServer::apply(zmq::socket_t& s, Channel c) const {
  if (!enabled_) return;
  const Served& sv = served_[static_cast<int>(c)];
  if (!sv.on)
    throw NetError(std::string("CURVE: the ") + channel_roles(c).name +
                   " socket's keys were not loaded (a CurveServer made for other sockets)");
  s.set(zmq::sockopt::curve_server, 1);
  s.set(zmq::sockopt::curve_secretkey, sv.secret);
  s.set(zmq::sockopt::zap_domain, channel_roles(c).domain);
}

void CurveServer::run() {
  zmq::pollitem_t item{zap_.handle(), 0, ZMQ_POLLIN, 0};
  std::vector<zmq::message_t> req;
  while (!stop_) {
    poll_items(&item, 1, 50);
    if (!(item.revents & ZMQ_POLLIN)) continue;
    req.clear();
    if (!zmq::recv_multipart(zap_, std::back_inserter(req), zmq::recv_flags::dontwait)) continue;
    // ZAP 1.0 request: version, request id, domain, address, identity, mechanism, credentials...
    bool ok = false;
    std::string why = "malformed ZAP request";
    if (req.size() >= 7 && req[5].to_string_view() == "CURVE" && req[6].size() == 32) {
      const Served* sv = nullptr;
      const ChannelRoles* roles = nullptr;
      for (int c = 0; c < kChannelCount; ++c)
        if (served_[c].on && req[2].to_string_view() == kChannels[c].domain) {
          sv = &served_[c];
          roles = &kChannels[c];
        }
      char z85[41] = {0};
      zmq_z85_encode(z85, static_cast<const uint8_t*>(req[6].data()), 32);
      ok = sv && sv->allowed.count(z85) > 0;
      if (!ok) {
        ++refused_;
        why = sv ? std::string("client key is not a ") + roles->client + " key" : "unknown ZAP domain";
        // a refused client retries its handshake forever: say so once per key (at most 1000 keys).
        if (logged_.size() < 1000 && logged_.insert(z85).second) {
          ++refused_keys_;
          if (sv)
            MCIL_LOG(warn) << "CURVE: refused a client of the " << roles->name << " socket from "
                           << req[3].to_string_view() << " with key " << z85 << ": only " << roles->client
                           << " keys are admitted there (a " << roles->client
                           << " key of its own goes in net.curve_key_dir/" << roles->client << ".<name>.pub)";
          else
            MCIL_LOG(warn) << "CURVE: refused a client from " << req[3].to_string_view() << " on ZAP domain '"
                           << req[2].to_string_view() << "', which no socket here serves";
        }
      }
    }
    const std::string id = req.size() >= 2 ? req[1].to_string() : "";
    zap_.send(zmq::str_buffer("1.0"), zmq::send_flags::sndmore);
    zap_.send(zmq::buffer(id), zmq::send_flags::sndmore);
    zap_.send(zmq::buffer(std::string(ok ? "200" : "400")), zmq::send_flags::sndmore);
    zap_.send(zmq::buffer(std::string(ok ? "OK" : why)), zmq::send_flags::sndmore);
    zap_.send(zmq::str_buffer(""), zmq::send_flags::sndmore);
    zap_.send(zmq::str_buffer(""));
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
