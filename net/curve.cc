#include "net/curve.h"

#include <sys/stat.h>

#include <filesystem>
#include <iterator>
#include <vector>
#include <zmq_addon.hpp>

#include "common/atomic_file.h"
#include "common/log.h"
#include "net/socket_util.h"
#include "net/wire.h"

namespace mcil::net {

namespace {

// one z85 key from a file: 40 characters, surrounding whitespace ignored, decodable.
std::string read_key(const std::filesystem::path& p) {
  std::string s;
  try {
    s = read_file(p.string());
  } catch (const std::exception& e) {
    throw NetError("CURVE key " + p.string() + ": " + e.what() +
                   " (net.curve_key_dir must hold server.pub/.secret and client.pub/.secret; `mcil net-keygen`)");
  }
  while (!s.empty() && std::isspace(static_cast<unsigned char>(s.back()))) s.pop_back();
  while (!s.empty() && std::isspace(static_cast<unsigned char>(s.front()))) s.erase(s.begin());
  uint8_t raw[32];
  if (s.size() != 40 || !zmq_z85_decode(raw, s.c_str()))
    throw NetError("CURVE key " + p.string() + " is not a 40-character z85 key (made by `mcil net-keygen`)");
  return s;
}

std::filesystem::path dir_of(const proto::NetConfig& n) { return std::filesystem::path(n.curve_key_dir()); }

}  // namespace

CurveServer::CurveServer(zmq::context_t& ctx, const proto::NetConfig& n) {
  if (n.curve_key_dir().empty()) return;
  const auto dir = dir_of(n);
  secret_ = read_key(dir / "server.secret");
  read_key(dir / "server.pub");
  allowed_.insert(read_key(dir / "client.pub"));
  std::error_code ec;
  if (std::filesystem::is_directory(dir / "authorized", ec))
    for (const auto& e : std::filesystem::directory_iterator(dir / "authorized"))
      if (e.path().extension() == ".pub") allowed_.insert(read_key(e.path()));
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

void CurveServer::apply(zmq::socket_t& s) const {
  if (!enabled_) return;
  s.set(zmq::sockopt::curve_server, 1);
  s.set(zmq::sockopt::curve_secretkey, secret_);
  s.set(zmq::sockopt::zap_domain, "mcil");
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
      char z85[41] = {0};
      zmq_z85_encode(z85, static_cast<const uint8_t*>(req[6].data()), 32);
      ok = allowed_.count(z85) > 0;
      if (!ok) {
        ++refused_;
        why = "client key not authorized";
        // a refused client retries its handshake forever: say so once per key.
        if (logged_.insert(z85).second && logged_.size() < 1000)
          MCIL_LOG(warn) << "CURVE: refused a client from " << req[3].to_string_view() << " with unknown key " << z85
                         << " (add it to "
                         << "net.curve_key_dir/authorized/*.pub to admit it)";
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

void curve_client(zmq::socket_t& s, const proto::NetConfig& n) {
  if (n.curve_key_dir().empty()) return;
  const auto dir = dir_of(n);
  s.set(zmq::sockopt::curve_serverkey, read_key(dir / "server.pub"));
  s.set(zmq::sockopt::curve_publickey, read_key(dir / "client.pub"));
  s.set(zmq::sockopt::curve_secretkey, read_key(dir / "client.secret"));
}

void curve_keygen(const std::string& dir) {
  for (const char* who : {"server", "client"}) {
    char pub[41], sec[41];
    if (zmq_curve_keypair(pub, sec) != 0)
      throw NetError(std::string("zmq_curve_keypair failed: ") + zmq_strerror(zmq_errno()) +
                     " (libzmq built without CURVE?)");
    const std::string base = (std::filesystem::path(dir) / who).string();
    write_file_atomic(base + ".pub", std::string(pub) + "\n");
    const mode_t old = umask(077);  // the secret is never readable by others, not even briefly
    try {
      write_file_atomic(base + ".secret", std::string(sec) + "\n");
    } catch (...) {
      umask(old);
      throw;
    }
    umask(old);
  }
}

}  // namespace mcil::net
